"""The planner worker process: a hurried run comes back early with a usable plan."""

from __future__ import annotations

import dataclasses
import threading
import time

from dispatcher.core import Event, PlanReady
from dispatcher.service import ProcessPlanner
from schemas.config import AcoConfig
from tests.dispatcher.harness import Harness, fast_fleet, order

BUDGET_S = 30.0


def test_hurry_cuts_a_long_run_short() -> None:
    """A run with a 30 s budget, hurried, returns before its budget with every task planned.

    Not timed against a wall-clock bound of its own: an unhurried run searches for its
    whole budget (MaxRuntime; no_improvement is out of reach), so "came back, searched
    less than BUDGET_S" is what being hurried looks like, however loaded the machine.
    How quickly hurry() takes effect is a benchmark's number."""
    cfg = fast_fleet(3)
    cfg = cfg.model_copy(update={"planner": cfg.planner.model_copy(update={
        "aco": AcoConfig(time_limit_s=BUDGET_S, no_improvement=1_000_000)})})
    h = Harness.make(cfg)
    h.all_alive()
    h.inline_planning = False
    stations = [f"s{i:02d}" for i in range(1, 13)]
    h.submit(order("o1", *((s, 0, 600) for s in stations)))
    # A full run: the one a new order starts is quick (QUICK_LIMIT_S), never hurried.
    request = dataclasses.replace(h.pending.pop().request, quick=False)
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
        assert done.wait(BUDGET_S), "the hurried run did not come back within its budget"
        took = time.monotonic() - t0
        ev = got[0]
        assert isinstance(ev, PlanReady), ev
        planned = {pt.task_id for ro in ev.outcome.robots.values() for pt in ro.tasks}
        assert planned == {f"t{i}" for i in range(len(stations))}
        # The planner's own clock: the ACO stopped short of its MaxRuntime, i.e. on the hurry.
        assert ev.outcome.seconds < BUDGET_S, ev.outcome.seconds
        print(f"hurried run back {took:.3f} s after hurry(), searched {ev.outcome.seconds:.2f} s")
        # The next run is not hurried by the last one's flag.
        done.clear()
        got.clear()
        planner.submit(request, finished)
        assert not done.wait(1.0)
        planner.hurry()
        assert done.wait(BUDGET_S)
        assert isinstance(got[0], PlanReady) and got[0].outcome.seconds < BUDGET_S
    finally:
        planner.close()
