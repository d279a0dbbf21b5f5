"""The simulated robot follows plans on their schedule (planner.motion semantics)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.motion import distance_at_time, rotation_time, run_time, time_path
from robot_agent.kinematics import MotionState, Phase, RunProfile, advance, predict, scaled
from schemas.config import Kinematics
from schemas.robot import Plan, RobotMode, Waypoint
from tests.robot_agent.helpers import timed_plan

KIN = Kinematics(max_speed=1.0, max_accel=1.0, max_decel=1.0, rotation_rate=math.pi / 2)
ROUTE = [(1.0, 1.0), (3.0, 1.0), (5.0, 1.0), (5.0, 4.0), (2.0, 4.0)]


def _run(state: MotionState, t_end: float, dt: float, kin: Kinematics = KIN):
    """Tick like the agent does; returns final state, events, and first tick at each waypoint."""
    events = []
    reached: dict[int, float] = {}
    t = state.t
    while t < t_end:
        t = min(t + dt, t_end)
        state, evs = advance(state, t, kin)
        events += evs
        reached.setdefault(state.waypoint_index, t)
    return state, events, reached


def test_profile_from_rest_is_the_shared_trapezoid() -> None:
    """RunProfile with v0 = 0 reproduces planner.motion's run_time and distance_at_time."""
    for length in (0.2, 0.9, 1.0, 3.7):
        prof = RunProfile.build(length, 0.0, KIN)
        assert prof.duration == pytest.approx(run_time(length, KIN))
        for frac in (0.1, 0.3, 0.5, 0.8, 0.99):
            t = frac * prof.duration
            assert prof.at(t) == pytest.approx(distance_at_time(t, length, KIN))


@pytest.mark.parametrize("speed_factor", [1.0, 10.0, 20.0, 50.0])
def test_arrivals_match_schedule_at_speed_factors(speed_factor: float) -> None:
    """At the agent's tick (0.1 fleet s, at most 50 Hz wall) waypoints are reached at their t."""
    dt = max(0.1, speed_factor / 50.0)
    plan = timed_plan("r1", ROUTE, 0.0, 2.0, KIN, tasks=[(2, 0.0, 1.5), (4, 0.0, 0.5)])
    st = MotionState.adopt(plan, MotionState.idle(1.0, 1.0, 0.0, 0.0), 0.0, KIN)
    st, events, reached = _run(st, plan.waypoints[-1].t + 2.0, dt)
    arrived = {e.task.task_id: e.t for e in events if e.kind == "task_arrived"}
    for task in plan.tasks:
        assert arrived[task.task_id] == pytest.approx(plan.waypoints[task.waypoint_index].t,
                                                      abs=1e-6)
    # Every later waypoint is first reported by the tick that follows its planned time.
    for i, wp in enumerate(plan.waypoints[1:], start=1):
        first = min(t for idx, t in reached.items() if idx >= i)
        assert wp.t - 1e-6 <= first <= wp.t + dt + 1e-6, (i, wp.t, first)
    # And the ticked robot is exactly at each waypoint at its t.
    ticked = MotionState.adopt(plan, MotionState.idle(1.0, 1.0, 0.0, 0.0), 0.0, KIN)
    for wp in plan.waypoints:
        while ticked.t + dt < wp.t:
            ticked, _ = advance(ticked, ticked.t + dt, KIN)
        at, _ = advance(ticked, wp.t, KIN)
        assert (at.x, at.y) == pytest.approx((wp.x, wp.y), abs=1e-6)
    assert st.phase == Phase.DONE and (st.x, st.y) == pytest.approx(ROUTE[-1])


def test_rotation_in_place_costs_time() -> None:
    """A 90 degree corner adds rotation_time: the robot turns in place, then drives."""
    plan = timed_plan("r1", [(0.0, 0.0), (2.0, 0.0), (2.0, 2.0)], 0.0, 0.0, KIN)
    corner_t = plan.waypoints[1].t
    rot = rotation_time(math.pi / 2, KIN)
    assert plan.waypoints[2].t == pytest.approx(corner_t + rot + run_time(2.0, KIN))
    st = MotionState.adopt(plan, MotionState.idle(0.0, 0.0, 0.0, 0.0), 0.0, KIN)
    mid, _ = advance(st, corner_t + rot / 2, KIN)
    assert (mid.x, mid.y) == pytest.approx((2.0, 0.0))
    assert mid.theta == pytest.approx(math.pi / 4) and mid.mode() == RobotMode.MOVING
    assert mid.speed == 0.0
    end, _ = advance(mid, plan.waypoints[2].t, KIN)
    assert (end.x, end.y) == pytest.approx((2.0, 2.0))
    before, _ = advance(st, plan.waypoints[2].t - 0.05, KIN)
    assert before.y < 2.0 - 1e-4


def test_waits_at_hold_until_planned_time() -> None:
    """A duplicate waypoint is a hold: the robot leaves only at the hold's t."""
    plan = timed_plan("r1", [(0.0, 0.0), (2.0, 0.0), (4.0, 0.0)], 0.0, 1.0, KIN, holds={1: 3.0})
    hold_end = plan.waypoints[2].t
    st = MotionState.adopt(plan, MotionState.idle(0.0, 0.0, 0.0, 0.0), 0.0, KIN)
    st, _ = advance(st, hold_end - 0.01, KIN)
    assert (st.x, st.y) == pytest.approx((2.0, 0.0)) and st.mode() == RobotMode.WAITING
    st, _ = advance(st, hold_end + 0.5, KIN)
    assert st.x > 2.0
    st, _ = advance(st, plan.waypoints[-1].t, KIN)
    assert st.x == pytest.approx(4.0)


def test_service_waits_for_window_and_reports_fleet_stamps() -> None:
    """Arrived at the planned arrival, started when the window opens, done after service."""
    plan = timed_plan("r1", [(0.0, 0.0), (2.0, 0.0)], 0.0, 0.0, KIN, tasks=[(1, 10.0, 4.0)])
    arrival = plan.waypoints[1].t
    st = MotionState.adopt(plan, MotionState.idle(0.0, 0.0, 0.0, 0.0), 0.0, KIN)
    st, events, _ = _run(st, 20.0, 0.1)
    got = {e.kind: e.t for e in events}
    assert got["task_arrived"] == pytest.approx(arrival)
    assert got["task_started"] == pytest.approx(10.0)
    assert got["task_done"] == pytest.approx(14.0)
    mid, _ = advance(MotionState.adopt(plan, MotionState.idle(0.0, 0.0, 0.0, 0.0), 0.0, KIN),
                     12.0, KIN)
    assert mid.mode() == RobotMode.SERVING and mid.current_task() is not None


def test_late_robot_still_serves_full_service_time() -> None:
    """At half speed the robot is late, but it serves the whole service time."""
    plan = timed_plan("r1", [(0.0, 0.0), (4.0, 0.0), (6.0, 0.0)], 0.0, 0.0, KIN,
                      tasks=[(1, 0.0, 3.0)])
    slow = scaled(KIN, 0.5)
    st = MotionState.adopt(plan, MotionState.idle(0.0, 0.0, 0.0, 0.0), 0.0, slow)
    st, events, _ = _run(st, 40.0, 0.1, slow)
    got = {e.kind: e.t for e in events}
    assert got["task_arrived"] > plan.waypoints[1].t + 1.0
    assert got["task_done"] - got["task_started"] == pytest.approx(3.0)
    assert got["task_started"] == pytest.approx(got["task_arrived"])


def test_brake_stops_within_braking_distance_and_resumes() -> None:
    """Braking halts mid-run within v^2/2d; going again finishes the run from rest."""
    plan = timed_plan("r1", [(0.0, 0.0), (8.0, 0.0)], 0.0, 0.0, KIN)
    st = MotionState.adopt(plan, MotionState.idle(0.0, 0.0, 0.0, 0.0), 0.0, KIN)
    st, _ = advance(st, 3.0, KIN)
    x_brake, v = st.x, st.speed
    assert v == pytest.approx(1.0)
    st, _ = advance(st, 6.0, KIN, "brake")
    assert st.speed == 0.0 and st.x == pytest.approx(x_brake + v * v / 2 / KIN.max_decel)
    held, _ = advance(st, 9.0, KIN, "brake")
    assert held.x == st.x
    frozen, _ = advance(held, 9.5, KIN, "freeze")
    assert frozen.x == held.x
    done, _ = advance(frozen, 9.5 + run_time(8.0 - frozen.x, KIN), KIN)
    assert done.x == pytest.approx(8.0) and done.phase == Phase.DONE


def test_new_plan_while_moving_switches_smoothly() -> None:
    """Aligned: the robot keeps its speed into the lead-in; misaligned: it brakes first."""
    plan = timed_plan("r1", [(0.0, 0.0), (8.0, 0.0)], 0.0, 0.0, KIN)
    moving, _ = advance(MotionState.adopt(plan, MotionState.idle(0, 0, 0, 0.0), 0.0, KIN), 3.0,
                        KIN)
    ahead = timed_plan("r1", [(moving.x + 0.5, 0.0), (moving.x + 0.5, 3.0)], 0.0, 3.0, KIN,
                       plan_id="p2")
    st = MotionState.adopt(ahead, moving, 3.0, KIN)
    assert st.phase == Phase.RUN and st.speed == pytest.approx(1.0)
    nxt, _ = advance(st, 3.1, KIN)
    assert nxt.x > moving.x + 0.05
    side = timed_plan("r1", [(moving.x, 0.4), (moving.x, 3.0)], 0.0, 3.0, KIN, plan_id="p3")
    st = MotionState.adopt(side, moving, 3.0, KIN)
    assert st.route.legs[0].hold_index is None and st.route.legs[0].end_index is None
    end, _ = advance(st, 20.0, KIN)
    assert (end.x, end.y) == pytest.approx((moving.x, 3.0))


def test_prediction_from_a_report_matches_the_robot() -> None:
    """Another agent rebuilds a robot's motion from one state report and predicts it."""
    plan = timed_plan("r1", ROUTE, 0.0, 0.0, KIN, holds={2: 1.0})
    truth = MotionState.adopt(plan, MotionState.idle(1.0, 1.0, 0.0, 0.0), 0.0, KIN)
    for t_report in (1.0, 3.2, 5.5, 7.0, 9.0):
        at, _ = advance(truth, t_report, KIN)
        rebuilt = MotionState.from_report(plan, at.x, at.y, at.theta, at.speed,
                                          at.waypoint_index, at.mode(), t_report, KIN)
        times = [t_report + 0.1 * k for k in range(21)]
        for p, q in zip(predict(rebuilt, times, KIN), predict(at, times, KIN), strict=True):
            assert math.hypot(p[0] - q[0], p[1] - q[1]) < 0.05, (t_report, p, q)


def test_predict_fast_path_matches_advance() -> None:
    """predict() (formulas inside phases) gives the poses advance() gives, holds and turns too."""
    plan = timed_plan("r1", ROUTE, 0.0, 1.0, KIN, holds={2: 1.5}, tasks=[(3, 0.0, 1.0)])
    st = MotionState.adopt(plan, MotionState.idle(1.0, 1.0, 0.0, 0.0), 0.0, KIN)
    for start in (0.0, 2.3, 5.05, 8.7):
        base, _ = advance(st, start, KIN)
        times = [start + 0.1 * k for k in range(31)]
        slow = []
        cur = base
        for t in times:
            cur, _ = advance(cur, t, KIN)
            slow.append((cur.x, cur.y, cur.theta))
        fast = predict(base, times, KIN)
        for p, q in zip(fast, slow, strict=True):
            assert p == pytest.approx(q, abs=1e-9), (start, p, q)


def test_waypoint_index_during_a_hold_follows_the_schedule() -> None:
    """Holding at [j..b], the index is the last duplicate whose t has come, b only on leaving."""
    plan = timed_plan("r1", [(0.0, 0.0), (2.0, 0.0), (4.0, 0.0)], 0.0, 0.0, KIN,
                      holds={1: 2.0}, tasks=[(1, 0.0, 1.0)])
    # Waypoints: 0 start, 1 arrival (task), 2 service end, 3 hold end, 4 goal.
    wps = plan.waypoints
    assert len(wps) == 5
    st = MotionState.adopt(plan, MotionState.idle(0.0, 0.0, 0.0, 0.0), 0.0, KIN)
    at, _ = advance(st, wps[1].t + 0.01, KIN)
    assert at.waypoint_index == 1
    at, _ = advance(at, wps[2].t + 0.01, KIN)
    assert at.waypoint_index == 2
    at, _ = advance(at, wps[3].t - 0.01, KIN)
    assert at.waypoint_index == 2
    at, _ = advance(at, wps[3].t + 0.01, KIN)
    assert at.waypoint_index == 3 and at.phase != Phase.HOLD


def test_a_reverse_waypoint_is_reached_rear_first_without_turning() -> None:
    """Backing out (`Waypoint.reverse`): a robot facing east drives 2 m west with its body
    still facing east, at the times `time_path(allow_reverse=True)` planned, no rotation;
    a corner after the reversed run turns the body, not the direction of travel."""
    pts = np.asarray([(4.0, 1.0), (2.0, 1.0), (2.0, 3.0)])
    timed = time_path(pts, 0.0, 0.0, KIN, allow_reverse=True)
    assert [p.reverse for p in timed] == [False, True, False]
    assert timed[1].t == pytest.approx(run_time(2.0, KIN))  # no turn before backing
    assert timed[1].theta == pytest.approx(0.0)
    plan = Plan(robot_id="r1", plan_id="p1", revision=0, waypoints=[
        Waypoint(x=p.x, y=p.y, theta=p.theta, t=p.t, reverse=p.reverse) for p in timed])
    st = MotionState.adopt(plan, MotionState.idle(4.0, 1.0, 0.0, 0.0), 0.0, KIN)
    mid, _ = advance(st, timed[1].t / 2, KIN)
    assert mid.x < 4.0 - 0.1 and mid.theta == pytest.approx(0.0) and mid.speed > 0.0
    at, _ = advance(st, timed[1].t, KIN)
    assert (at.x, at.y, at.theta) == pytest.approx((2.0, 1.0, 0.0))
    end, _ = advance(st, timed[2].t, KIN)
    assert (end.x, end.y, end.theta) == pytest.approx((2.0, 3.0, math.pi / 2))
    assert predict(st, [timed[1].t / 2], KIN)[0][2] == pytest.approx(0.0)
    assert not any(p.reverse for p in time_path(pts, 0.0, 0.0, KIN))  # forward by default
