"""A hot standby's core: built ahead without a snapshot, restored at takeover under its epoch."""

from __future__ import annotations

import pytest

from dispatcher.core import DispatcherCore, PublishPlan, Tick
from dispatcher.journal_state import JournalState
from dispatcher.service import robot_parks, robot_starts
from schemas.fleet import FleetClock
from schemas.orders import TaskState
from schemas.robot import EventKind
from tests.dispatcher.harness import Harness, fast_fleet, order, warehouse_roadmap
from tests.ha.test_journal_state import Recorder


def test_a_restored_core_plans_and_republishes_under_its_epoch() -> None:
    """The old leader's journal folded into a replica; a core built before it was known
    takes over at epoch 42: its current plans come back stamped 42, a done task stays
    done, new plans carry 42 and the new incarnation."""
    cfg = fast_fleet(2)
    rec = Recorder()
    old = Harness.make(cfg, journal=rec)  # type: ignore[arg-type]
    old.all_alive()
    old.submit(order("o1", ("s01", 0, 300), ("s16", 0, 300)))
    old.tick(0.2)
    rid = next(t.robot_id for t in old.last_status("o1").tasks if t.task_id == "t0")
    assert rid is not None and all(p.epoch == 0 for p in old.plans)
    old.now = 30.0
    old.event(rid, EventKind.TASK_DONE, "o1", "t0")
    replica = JournalState()
    for b in rec.batches:
        replica.apply(b)
    rm = warehouse_roadmap(2)
    core = DispatcherCore(cfg, FleetClock(epoch=1e9, speed=cfg.speed), rm, robot_starts(cfg, rm),
                          incarnation="new", archive=replica, parks=robot_parks(cfg, rm))
    core.restore(replica.load(), epoch=42)
    assert core.current_plans() and all(p.epoch == 42 for p in core.current_plans())
    assert core.book.get("o1").tasks["t0"].state == TaskState.DONE
    h = Harness(core, now=31.0)
    h.all_alive()
    for _ in range(12):  # no robot states in this test: the settle period runs out
        h.tick(0.2)
    assert h.plans and all(p.epoch == 42 and p.plan_id.endswith(".new") for p in h.plans)
    assert min(p.revision for p in h.plans) > max(p.revision for p in old.plans)
    with pytest.raises(ValueError, match="handled nothing"):
        core.restore(replica.load(), epoch=43)
    assert [c for c in core.handle(Tick(40.0))
            if isinstance(c, PublishPlan) and c.plan.epoch != 42] == []
