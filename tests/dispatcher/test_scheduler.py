"""Committed legs and rebasing: new plans continue what a robot is doing, near where it is."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dispatcher.scheduler import OpenTask, PlannedTask, RobotOutcome, RobotView, commit, rebase
from planner.motion import move_shape
from schemas.config import Footprint, Kinematics
from schemas.orders import TimeWindow
from schemas.robot import Plan, PlanTask, Pose2D, RobotMode, RobotState, Waypoint
from tests.curves import blended_plan, distance_to

W = TimeWindow(earliest=0.0, latest=100.0)


def _line_plan() -> Plan:
    """Straight east along y=1 from x=0 to 4 (one waypoint a metre), a task at x=4."""
    wps = [Waypoint(x=float(i), y=1.0, theta=0.0, t=float(i)) for i in range(5)]
    wps.append(Waypoint(x=4.0, y=1.0, theta=0.0, t=6.0))  # the 2 s service hold
    return Plan(robot_id="r1", plan_id="r1", revision=7, waypoints=wps, tasks=[
        PlanTask(task_id="t", order_id="o", waypoint_index=4, window=W, service_time=2.0)])


def _view(plan: Plan | None, reached: int, lag: float = 0.0) -> RobotView:
    return RobotView("r1", Kinematics(), Footprint(), Pose2D(x=0.0, y=1.0), plan, reached, lag)


def _open() -> dict[tuple[str, str], OpenTask]:
    return {("o", "t"): OpenTask("o", "t", "s01", W, 2.0, "r1")}


def test_commit_keeps_the_plan_up_to_the_latency_horizon() -> None:
    """The planner starts the robot at the first waypoint planned after now + latency."""
    c = commit(_view(_line_plan(), reached=1), _open(), now=1.0, latency=1.5)
    assert [w.x for w in c.prefix] == [1.0, 2.0, 3.0]
    assert (c.start.x, c.start.ready_at) == (3.0, 3.0) and c.later == [("o", "t")]


def test_commit_takes_the_hold_with_a_task_on_it() -> None:
    """A commit point at a task keeps the task and its hold on the robot."""
    c = commit(_view(_line_plan(), reached=2), _open(), now=2.0, latency=2.0)
    assert [w.t for w in c.prefix] == [2.0, 3.0, 4.0, 6.0]
    assert [(t.task_id, i) for t, i in c.prefix_tasks] == [("t", 2)] and c.later == []
    assert c.start.ready_at == 6.0


def test_commit_shifts_a_robot_that_is_behind() -> None:
    """A lagging robot's committed times move by its lag."""
    c = commit(_view(_line_plan(), reached=1, lag=3.0), _open(), now=1.0, latency=0.5)
    assert c.prefix[0].t == 4.0


def test_idle_robot_starts_where_it_stands() -> None:
    """No plan: start at the pose once the plan can reach the robot."""
    c = commit(_view(None, -1), _open(), now=5.0, latency=2.0)
    assert c.prefix == [] and (c.start.x, c.start.ready_at) == (0.0, 7.0)


def _two_at_one_stop() -> Plan:
    """Two tasks at x=4: arrival 4, hold to 6 (task a), hold to 8 (task b), then on to x=5."""
    wps = [Waypoint(x=float(i), y=1.0, theta=0.0, t=float(i)) for i in range(5)]
    wps += [Waypoint(x=4.0, y=1.0, theta=0.0, t=6.0), Waypoint(x=4.0, y=1.0, theta=0.0, t=6.0),
            Waypoint(x=4.0, y=1.0, theta=0.0, t=8.0), Waypoint(x=5.0, y=1.0, theta=0.0, t=9.0)]
    return Plan(robot_id="r1", plan_id="r1", revision=7, waypoints=wps, tasks=[
        PlanTask(task_id="a", order_id="o", waypoint_index=4, window=W, service_time=2.0),
        PlanTask(task_id="b", order_id="o", waypoint_index=6, window=W, service_time=2.0)])


def test_commit_keeps_a_task_still_served_at_the_robots_stop() -> None:
    """Late at a two-task stop, the robot's index passed task a's hold: a stays in the plan."""
    open_ = {("o", k): OpenTask("o", k, "s01", W, 2.0, "r1") for k in ("a", "b")}
    c = commit(_view(_two_at_one_stop(), reached=6), open_, now=7.0, latency=0.2)
    assert sorted((t.task_id, i) for t, i in c.prefix_tasks) == [("a", 0), ("b", 0)]
    assert c.passed == []
    gone = commit(_view(_two_at_one_stop(), reached=7), open_, now=8.5, latency=0.2)
    assert sorted(gone.passed) == [("o", "a"), ("o", "b")]


def _outcome(plan: Plan) -> RobotOutcome:
    return RobotOutcome("r1", tuple(plan.waypoints), (PlannedTask("o", "t", 4, W, 2.0, 4.0),),
                        True, plan.revision, 0, commit_index=len(plan.waypoints) - 1)


def _state(x: float, index: int, speed: float, stamp: float,
           mode: RobotMode = RobotMode.MOVING) -> RobotState:
    return RobotState(stamp=stamp, robot_id="r1", pose=Pose2D(x=x, y=1.0), speed=speed,
                      plan_id="r1", revision=7, waypoint_index=index, mode=mode)


def test_rebase_moving_robot_starts_a_lead_ahead() -> None:
    """A moving robot's plan starts a little ahead of it on its run, never behind it."""
    plan = _line_plan()
    rb = rebase(_outcome(plan), _state(1.3, 1, 1.0, stamp=1.3), now=1.3, in_service={})
    assert rb is not None
    first = rb.waypoints[0]
    assert first.y == 1.0 and 1.3 < first.x <= 1.3 + 0.75
    assert rb.tasks[0].waypoint_index == next(
        i for i, w in enumerate(rb.waypoints) if math.isclose(w.x, 4.0))


def test_rebase_extrapolates_an_old_report() -> None:
    """A report older than the plan is projected on by speed x age (capped)."""
    plan = _line_plan()
    rb = rebase(_outcome(plan), _state(1.3, 1, 1.0, stamp=1.0), now=1.3, in_service={})
    assert rb is not None and rb.waypoints[0].x > 1.3 + 0.4


def test_rebase_standing_at_the_task_keeps_remaining_service() -> None:
    """Serving at the stop: the plan starts at the stop with only the service left."""
    plan = _line_plan()
    st = _state(4.0, 4, 0.0, stamp=5.0, mode=RobotMode.SERVING)
    rb = rebase(_outcome(plan), st, now=5.0, in_service={("o", "t"): 6.0})
    assert rb is not None and (rb.waypoints[0].x, rb.waypoints[0].y) == (4.0, 1.0)
    assert rb.tasks[0].waypoint_index == 0 and rb.tasks[0].service_time == 1.0


def test_rebase_gives_up_when_the_robot_is_on_a_later_plan() -> None:
    """A robot already on a later revision cannot be placed on this plan: None."""
    plan = _line_plan()
    st = _state(1.0, 1, 1.0, stamp=1.0).model_copy(update={"revision": 9})
    assert rebase(_outcome(plan), st, now=1.0, in_service={}) is None


def test_rebase_gives_up_when_the_robot_passed_the_commit_point() -> None:
    """Planning slower than the commit horizon: past the commit point, no plan (replan)."""
    plan = _line_plan()
    out = dataclasses.replace(_outcome(plan), commit_index=2)
    assert rebase(out, _state(3.5, 3, 1.0, stamp=3.5), now=3.5, in_service={}) is None
    assert rebase(out, _state(1.5, 1, 1.0, stamp=1.5), now=1.5, in_service={}) is not None


def test_rebase_robot_on_its_lead_in_gets_a_plan_it_can_take() -> None:
    """Short of waypoint 0 (driving its lead-in, or waiting on it): start by the robot.

    Seen in the demo: a robot waiting 0.85 m before its plan's first waypoint got that
    waypoint as the new plan's start, twice, and refused both (tolerance 0.75 m)."""
    plan = _line_plan()
    waiting = _state(-0.85, 0, 0.0, stamp=1.0)
    rb = rebase(_outcome(plan), waiting, now=1.0, in_service={})
    assert rb is not None
    first = rb.waypoints[0]
    assert math.hypot(first.x + 0.85, first.y - 1.0) <= 0.4 + 1e-9  # the lead, no more
    assert first.x > -0.85 and first.theta == 0.0  # ahead, facing waypoint 0
    assert (rb.waypoints[1].x, rb.waypoints[1].y) == (0.0, 1.0)  # waypoint 0 is kept
    assert rb.waypoints[rb.tasks[0].waypoint_index].x == 4.0


def test_rebase_close_before_waypoint_0_still_leads_past_it() -> None:
    """Within the lead of waypoint 0 the old rule holds: start a lead ahead, on the run."""
    plan = _line_plan()
    rb = rebase(_outcome(plan), _state(-0.2, 0, 1.0, stamp=1.0), now=1.0, in_service={})
    assert rb is not None and 0.0 <= rb.waypoints[0].x <= 0.55


def test_the_drive_home_is_shortcut_like_the_legs() -> None:
    """`[roadmap] smoothing = "shortcut"` also cuts the drive back to the park: fewer
    waypoints, no longer, the same end; "none" keeps the lattice's."""
    from dispatcher.scheduler import home_leg
    from planner.mapgen import generate_warehouse
    from planner.metrics import path_metrics
    from planner.motion import TimedPoint
    from planner.roadmap import build_roadmap
    from schemas.mapspec import RoadmapSpec, WarehouseMapSpec

    grid = generate_warehouse(WarehouseMapSpec())
    kin = Kinematics()
    drives = {}
    for mode in ("none", "shortcut"):
        rm = build_roadmap(grid, Footprint(), RoadmapSpec.model_validate({"smoothing": mode}))
        x, y = rm.station_xy("s13")
        drives[mode] = home_leg(rm, TimedPoint(x, y, 0.0, 0.0), rm.station_xy("dock1"), kin)
    lat, cut = ([(p.x, p.y) for p in drives[m]] for m in ("none", "shortcut"))
    assert cut[-1] == lat[-1] and len(cut) < len(lat)
    assert path_metrics(cut, math.pi / 8).length <= path_metrics(lat, math.pi / 8).length
    assert drives["shortcut"][-1].t < drives["none"][-1].t


def _curved_plan() -> Plan:
    plan = blended_plan("r1", [(1.0, 1.0), (5.0, 1.0), (5.0, 5.0)], 0.0, 0.0, Kinematics())
    return plan.model_copy(update={"plan_id": "r1", "revision": 7})


def test_commit_is_never_inside_a_curve() -> None:
    """A horizon that falls on an arc extends the committed stretch to the arc's end: the
    new route, which starts at rest with a straight move, joins where the robot drives
    straight."""
    plan = _curved_plan()
    bent = [i for i, w in enumerate(plan.waypoints) if w.curvature != 0.0]
    now = plan.waypoints[bent[2]].t - 0.01
    c = commit(_view(plan, reached=1), {}, now=now, latency=0.0)
    last = len(c.prefix)  # prefix = waypoints 1..last
    assert last == bent[-1] and plan.waypoints[last + 1].curvature == 0.0
    assert (c.start.x, c.start.y) == (plan.waypoints[last].x, plan.waypoints[last].y)


def test_rebase_in_a_curve_leads_on_along_the_arc() -> None:
    """A robot driving a blended corner gets its plan led in by a point on the arc ahead,
    headed along it, so that the move from there keeps the plan's curvature."""
    plan = _curved_plan()
    wps = plan.waypoints
    xy = [(w.x, w.y) for w in wps]
    kappa = [w.curvature for w in wps]
    k = next(i for i, w in enumerate(wps) if w.curvature != 0.0) + 1
    out = RobotOutcome("r1", tuple(wps), (), True, plan.revision, 0,
                       commit_index=len(wps) - 1)
    st = RobotState(stamp=wps[k].t, robot_id="r1", pose=Pose2D(x=wps[k].x, y=wps[k].y,
                                                               theta=wps[k].theta),
                    speed=0.7, plan_id="r1", revision=7, waypoint_index=k,
                    mode=RobotMode.MOVING)
    rb = rebase(out, st, now=wps[k].t, in_service={})
    assert rb is not None
    first, nxt = rb.waypoints[0], rb.waypoints[1]
    assert distance_to(np.asarray(xy), np.asarray(kappa), first.x, first.y) < 1e-9
    assert 0.3 < math.hypot(first.x - wps[k].x, first.y - wps[k].y) < 0.75
    assert nxt.curvature != 0.0 and first.theta != wps[k].theta
    start = move_shape(first.x, first.y, nxt.x, nxt.y, nxt.curvature)[0]
    assert math.remainder(start - first.theta, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
