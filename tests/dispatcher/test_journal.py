"""The SQLite journal: what the core writes comes back on restart, tasks done stay done."""

from __future__ import annotations

import sqlite3
from pathlib import Path

from dispatcher.journal import Journal
from schemas.orders import OrderAccepted, OrderState, TaskState
from schemas.robot import EventKind
from tests.dispatcher.harness import Harness, fast_fleet, order


def test_journal_is_in_wal_mode(tmp_path: Path) -> None:
    """The file is opened in WAL mode (readers never block the writer)."""
    j = Journal(tmp_path / "j.db")
    mode = sqlite3.connect(tmp_path / "j.db").execute("PRAGMA journal_mode").fetchone()[0]
    j.close()
    assert mode == "wal"


def test_restart_resumes_orders_tasks_and_revisions(tmp_path: Path) -> None:
    """A core rebuilt from the journal knows every accepted order, done tasks, the last plans."""
    cfg = fast_fleet(2)
    j = Journal(tmp_path / "j.db")
    h = Harness.make(cfg, journal=j)
    j.write(h.core.initial_ops())
    h.all_alive()
    h.submit(order("o1", ("s01", 0, 300), ("s16", 0, 300)))
    h.submit(order("o2", ("s05", 0, 300)))
    h.tick(0.2)
    done_rid = next(t.robot_id for t in h.last_status("o1").tasks if t.task_id == "t0")
    assert done_rid is not None
    h.now = 30.0
    h.event(done_rid, EventKind.TASK_ARRIVED, "o1", "t0")
    h.event(done_rid, EventKind.TASK_DONE, "o1", "t0")
    last_rev = max(p.revision for p in h.plans)
    j.close()

    j2 = Journal(tmp_path / "j.db")
    snap = j2.load()
    assert [o.order_id for o in snap.orders] == ["o1", "o2"]
    assert snap.max_revision == last_rev and snap.epoch == h.core.clock.epoch
    h2 = Harness.make(cfg, journal=j2, snapshot=snap, now=31.0)
    o1 = h2.core.book.get("o1")
    assert o1.tasks["t0"].state == TaskState.DONE and o1.state == OrderState.IN_PROGRESS
    assert o1.tasks["t1"].state == TaskState.ASSIGNED
    # The same content is still a duplicate after the restart.
    again = h2.submit(order("o1", ("s01", 0, 300), ("s16", 0, 300)))
    assert isinstance(again, OrderAccepted) and again.duplicate
    h2.all_alive()
    for _ in range(12):  # no robot states come in this test: the settle period runs out
        h2.tick(0.2)
    assert h2.plans and min(p.revision for p in h2.plans) > last_rev
    planned = {(t.order_id, t.task_id) for p in h2.plans for t in p.tasks}
    assert ("o1", "t0") not in planned  # done stays done: never planned again
    assert j2.done_counts() == {("o1", "t0"): 1}
    j2.close()


def test_accept_is_journaled_before_the_reply(tmp_path: Path) -> None:
    """The core puts the journal write ahead of the accept reply in its commands."""
    from dispatcher.core import OrderSubmitted, Persist, Reply

    h = Harness.make()
    cmds = h.core.handle(OrderSubmitted(0.0, 1, order("o1", ("s01", 0, 300)).to_bytes()))
    kinds = [type(c) for c in cmds]
    assert kinds.index(Persist) < kinds.index(Reply)


def test_robot_that_died_during_the_restart_loses_its_tasks(tmp_path: Path) -> None:
    """After a restart, a robot with tasks that never shows up again is treated as lost."""
    cfg = fast_fleet(2)
    j = Journal(tmp_path / "j.db")
    h = Harness.make(cfg, journal=j)
    h.all_alive()
    h.submit(order("o1", ("s01", 0, 300)))
    h.tick(0.2)
    rid = next(t.robot_id for t in h.last_status("o1").tasks)
    assert rid is not None
    other = "r2" if rid == "r1" else "r1"
    j.close()
    j2 = Journal(tmp_path / "j.db")
    h2 = Harness.make(cfg, journal=j2, snapshot=j2.load(), now=10.0)
    from dispatcher.core import RobotAppeared

    h2.feed(RobotAppeared(h2.now, other))  # only the other robot is still there
    # SETTLE_TICKS of waiting for it, then suspect for suspect_s, then its task moves.
    for _ in range(14 + round(cfg.dispatcher.suspect_s / 0.2) + 1):
        h2.tick(0.2)
    assert [t.task_id for t in h2.last_plan(other).tasks] == ["t0"]
    assert h2.last_plan(rid).tasks == []
    j2.close()


def test_only_each_robots_latest_plan_is_kept(tmp_path: Path) -> None:
    """Plan rows stay one per robot however many revisions go out; load() is unchanged."""
    from dispatcher.journal import SavePlan
    from schemas.robot import Plan, Waypoint

    def plan(rid: str, rev: int) -> Plan:
        return Plan(stamp=float(rev), robot_id=rid, plan_id=rid, revision=rev,
                    waypoints=[Waypoint(x=float(rev), y=0.0, theta=0.0, t=float(rev))],
                    tasks=[])

    j = Journal(tmp_path / "j.db")
    for rev in range(300):
        j.write([SavePlan(plan(("r1", "r2", "r3")[rev % 3], rev))])
    j.write([SavePlan(plan("r1", 300))])
    rows = sqlite3.connect(tmp_path / "j.db").execute(
        "SELECT robot_id, revision FROM plans ORDER BY robot_id").fetchall()
    assert rows == [("r1", 300), ("r2", 298), ("r3", 299)]
    snap = j.load()
    assert snap.max_revision == 300
    assert {rid: p.revision for rid, p in snap.plans.items()} == {"r1": 300, "r2": 298, "r3": 299}
    assert snap.plans["r2"].waypoints[0].x == 298.0
    j.close()
