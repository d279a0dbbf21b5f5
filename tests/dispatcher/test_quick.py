"""A quick run plans the robots near the work it places; the others keep their plans."""

from __future__ import annotations

import dataclasses

from dispatcher.core import PlanFailed, PlanReady
from dispatcher.quick import IDLE_ROBOTS, NEAR_ROBOTS, quick_movers
from dispatcher.scheduler import OpenTask, RobotView, solve
from schemas.config import default_fleet
from schemas.orders import TimeWindow
from schemas.robot import Pose2D
from tests.dispatcher.harness import Harness, fast_fleet, order

_RC = default_fleet(1).robots[0]


def _view(rid: str, x: float, triggered: bool = False, frozen: bool = False) -> RobotView:
    return RobotView(rid, _RC.kinematics, _RC.footprint, Pose2D(x=x, y=0.0),
                     triggered=triggered, frozen=frozen)


def _task(oid: str, station: str, robot: str | None = None) -> OpenTask:
    return OpenTask(oid, "t0", station, TimeWindow(earliest=0.0, latest=100.0), 1.0, robot)


def test_the_nearest_robots_and_the_nearest_idle_ones_plan_a_new_task() -> None:
    """Ten robots on a line, one metre apart; a task at x = 2.2: the NEAR_ROBOTS nearest
    (r2, r3, r1, r4) and the IDLE_ROBOTS nearest of those holding no task (r0 and r5:
    r1 to r4 hold some), plus a robot that must be replanned anyway; a frozen robot
    never, and its task is one to place."""
    views = [_view(f"r{i}", float(i), triggered=(i == 8), frozen=(i == 9)) for i in range(10)]
    held = [_task(f"h{i}", "far", f"r{i}") for i in (1, 2, 3, 4, 9)]
    where = {"s": (2.2, 0.0), "far": (50.0, 0.0)}.__getitem__
    movers = quick_movers(views, [*held[:4], _task("new", "s")], where)
    assert movers == {"r1", "r2", "r3", "r4", "r0", "r5", "r8"}
    assert NEAR_ROBOTS == 4 and IDLE_ROBOTS == 2
    # The frozen robot's task waits to be placed too: the robots near "far" plan it.
    movers = quick_movers(views, held, where)
    assert movers is not None and "r9" not in movers and {"r7", "r6"} <= movers


def test_nothing_to_place_plans_the_triggered_robots_or_everyone() -> None:
    views = [_view("r0", 0.0), _view("r1", 1.0, triggered=True)]
    assert quick_movers(views, [_task("a", "s", "r0")], lambda s: (0.0, 0.0)) == {"r1"}
    assert quick_movers(views[:1], [_task("a", "s", "r0")], lambda s: (0.0, 0.0)) is None


def test_a_new_order_replans_the_robots_near_it_and_no_others() -> None:
    """Eight robots at the docks (y = 0.75, x = 1.25 to 18.75), each holding a task at a
    far station. A new order at s01 (x = 5.25): the quick run plans the robots nearest
    to it; the others are held, get no new plan, and keep their tasks."""
    h = Harness.make(fast_fleet(8))
    h.all_alive()
    far = ["s13", "s14", "s15", "s16", "s13", "s14", "s15", "s16"]
    for i, s in enumerate(far):
        h.submit(order(f"o{i}", (s, 0, 3000)))
    h.tick(30.0)  # the full run that improves on the quick ones
    before = {rid: t.plan for rid, t in h.core.robots.items()}
    holders = {oid: h.last_status(oid).tasks[0].robot_id for oid in
               (f"o{i}" for i in range(8))}
    h.inline_planning = False
    h.submit(order("new", ("s01", 0, 3000)))
    (start,) = h.pending
    req = start.request
    assert req.quick
    movers = {v.robot_id for v in req.robots if not v.held}
    assert {"r2", "r3"} <= movers and "r8" not in movers and len(movers) < 8
    n = len(h.plans)
    h.run_planning()
    replanned = {p.robot_id for p in h.plans[n:]}
    assert replanned <= movers
    assert all(h.core.robots[r].plan is before[r] for r in h.core.robots if r not in movers)
    assert h.last_status("new").tasks[0].robot_id in movers
    for oid, rid in holders.items():
        if rid not in movers:
            assert h.last_status(oid).tasks[0].robot_id == rid


def test_a_task_the_near_robots_could_not_take_is_tried_by_all_at_once() -> None:
    """A quick run left a task unplaced (only the robots near it were planned): the full
    run follows at once, not after the pause in orders it waits for otherwise (a stream
    of orders may never pause); once per task."""
    h = Harness.make(fast_fleet(8))
    h.all_alive()
    h.inline_planning = False
    h.submit(order("o1", ("s01", 0, 3000)))
    (start,) = h.pending
    h.pending.clear()
    outcome = solve(start.request, h.core.roadmap)
    key = ("o1", "t0")
    unplaced = dataclasses.replace(
        outcome, robots={}, unserved={key: "no feasible insertion (test)"})
    h.feed(PlanReady(h.now, unplaced))
    assert h.core.improve_at == h.now and key in h.core.widened
    h.tick(0.0)
    (full,) = h.pending
    assert not full.request.quick and not any(v.held for v in full.request.robots)
    h.pending.clear()
    h.feed(PlanFailed(h.now, "dropped"))
    h.submit(order("o2", ("s02", 0, 3000)))  # another quick run leaves o1 out again
    (again,) = h.pending
    assert again.request.quick
    h.pending.clear()
    h.feed(PlanReady(h.now, unplaced))
    assert h.core.improve_at > h.now  # tried by all once already: the usual pause
