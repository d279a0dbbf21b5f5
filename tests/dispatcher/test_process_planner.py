"""The planner worker process: a hurried run comes back early with a usable plan."""

from __future__ import annotations

import threading
import time

from dispatcher.core import Event, PlanReady
from dispatcher.service import ProcessPlanner
from schemas.config import AcoConfig
from tests.dispatcher.harness import Harness, fast_fleet, order

BUDGET_S = 30.0


def test_hurry_cuts_a_long_run_short() -> None:
    """A run with a 30 s budget returns within seconds of hurry(), every task planned."""
    cfg = fast_fleet(3)
    cfg = cfg.model_copy(update={"planner": cfg.planner.model_copy(update={
        "aco": AcoConfig(time_limit_s=BUDGET_S, no_improvement=1_000_000)})})
    h = Harness.make(cfg)
    h.all_alive()
    h.inline_planning = False
    stations = [f"s{i:02d}" for i in range(1, 13)]
    h.submit(order("o1", *((s, 0, 600) for s in stations)))
    request = h.pending.pop().request
    rm = h.core.roadmap
    robot = cfg.robots[0]
    planner = ProcessPlanner(rm, robot.kinematics, robot.footprint)
    try:
        got: list[Event] = []
        done = threading.Event()

        def finished(ev: Event) -> None:
            got.append(ev)
            done.set()

        planner.submit(request, finished)
        time.sleep(0.5)
        assert not done.is_set()  # still searching on its 30 s budget
        t0 = time.monotonic()
        planner.hurry()
        assert done.wait(BUDGET_S / 3), "the hurried run did not come back"
        took = time.monotonic() - t0
        ev = got[0]
        assert isinstance(ev, PlanReady), ev
        planned = {pt.task_id for ro in ev.outcome.robots.values() for pt in ro.tasks}
        assert planned == {f"t{i}" for i in range(len(stations))}
        assert took < BUDGET_S / 3
        # The next run is not hurried by the last one's flag.
        done.clear()
        got.clear()
        planner.submit(request, finished)
        assert not done.wait(1.0)
        planner.hurry()
        assert done.wait(BUDGET_S / 3)
    finally:
        planner.close()
