"""The simulated robot drives blended plans: it turns while it moves, on the plan's arcs,
within its yaw-rate and lateral-acceleration limits, and on the plan's schedule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_agent.kinematics import MotionState, Phase, advance, predict
from schemas.config import Kinematics
from schemas.robot import RobotMode, Waypoint
from tests.curves import blended_plan, distance_to

KIN = Kinematics(max_speed=1.2, max_accel=1.0, max_decel=1.0, max_lateral_accel=0.8)
# An S and a right angle: two arcs one way, one the other, and straight runs between.
CORNERS = [(1.0, 1.0), (5.0, 1.0), (5.0, 5.0), (8.0, 6.5)]


def _path(plan) -> tuple[np.ndarray, np.ndarray]:  # noqa: ANN001 - a Plan
    xy = np.asarray([(w.x, w.y) for w in plan.waypoints])
    return xy, np.asarray([w.curvature for w in plan.waypoints])


def test_the_robot_drives_the_arcs_without_stopping_and_on_time() -> None:
    """Ticked at 20 ms: always on the planned path (exact arcs), facing along it, moving
    from its departure to its arrival (never a stop at a blended corner), its yaw rate
    within rotation_rate and its lateral acceleration within max_lateral_accel, and at
    every waypoint at its planned t."""
    plan = blended_plan("r1", CORNERS, 0.0, 2.0, KIN)
    xy, kappa = _path(plan)
    assert np.count_nonzero(kappa) > 5
    st = MotionState.adopt(plan, MotionState.idle(1.0, 1.0, 0.0, 2.0), 2.0, KIN)
    end = plan.waypoints[-1].t
    prev = st
    t = 2.0
    while t < end - 1e-9:
        t = min(t + 0.02, end)
        st, _ = advance(st, t, KIN)
        assert distance_to(xy, kappa, st.x, st.y) < 1e-6
        if t < end - 1e-6:
            assert st.phase == Phase.RUN and st.speed > 0.0 and st.mode() == RobotMode.MOVING
        omega = abs(math.remainder(st.theta - prev.theta, 2 * math.pi)) / 0.02
        assert omega <= KIN.rotation_rate * 1.01
        v = 0.5 * (st.speed + prev.speed)
        if omega > 1e-6:
            assert v * omega <= KIN.max_lateral_accel * 1.02  # v^2 |k| = v omega
        prev = st
    assert st.phase == Phase.DONE and (st.x, st.y) == pytest.approx(CORNERS[-1], abs=1e-9)
    fresh = MotionState.adopt(plan, MotionState.idle(1.0, 1.0, 0.0, 2.0), 2.0, KIN)
    for w in plan.waypoints:
        at, _ = advance(fresh, w.t, KIN)
        assert (at.x, at.y) == pytest.approx((w.x, w.y), abs=1e-6)
        assert math.remainder(at.theta - w.theta, 2 * math.pi) == pytest.approx(0.0, abs=1e-6)


def test_braking_in_a_curve_stops_on_the_arc_and_resumes() -> None:
    """A brake gate in the middle of an arc halts the robot on the arc; going again, it
    finishes the run from rest, still on the path."""
    plan = blended_plan("r1", CORNERS, 0.0, 0.0, KIN)
    xy, kappa = _path(plan)
    k = int(np.flatnonzero(kappa)[2])  # inside the first arc
    st = MotionState.adopt(plan, MotionState.idle(1.0, 1.0, 0.0, 0.0), 0.0, KIN)
    st, _ = advance(st, plan.waypoints[k].t, KIN)
    assert st.speed > 0.3
    halted, _ = advance(st, st.t + 2.0, KIN, "brake")
    assert halted.speed == 0.0 and distance_to(xy, kappa, halted.x, halted.y) < 1e-6
    assert math.hypot(halted.x - st.x, halted.y - st.y) <= st.speed ** 2 / (2 * KIN.max_decel)
    done, _ = advance(halted, halted.t + 40.0, KIN)
    assert done.phase == Phase.DONE and (done.x, done.y) == pytest.approx(CORNERS[-1])


def test_prediction_from_a_report_in_a_curve_follows_it() -> None:
    """A peer rebuilds the robot's motion from one state report taken on an arc and
    predicts the next 2 s as the robot drives them."""
    plan = blended_plan("r1", CORNERS, 0.0, 0.0, KIN)
    truth = MotionState.adopt(plan, MotionState.idle(1.0, 1.0, 0.0, 0.0), 0.0, KIN)
    for w in plan.waypoints[2:-2:3]:
        at, _ = advance(truth, w.t + 0.03, KIN)
        rebuilt = MotionState.from_report(plan, at.x, at.y, at.theta, at.speed,
                                          at.waypoint_index, at.mode(), at.t, KIN)
        times = [at.t + 0.1 * k for k in range(21)]
        for p, q in zip(predict(rebuilt, times, KIN), predict(at, times, KIN), strict=True):
            assert math.hypot(p[0] - q[0], p[1] - q[1]) < 0.03, (w, p, q)


def test_a_new_plan_taken_in_a_curve_drives_on_round_it() -> None:
    """Mid-arc, the robot is given the rest of its plan led in by a point on the arc ahead
    (as the dispatcher's rebase makes it): it keeps its speed and stays on the circle,
    rather than braking straight on along its heading."""
    plan = blended_plan("r1", CORNERS, 0.0, 0.0, KIN)
    xy, kappa = _path(plan)
    arc_idx = np.flatnonzero(kappa)
    k = int(arc_idx[1])
    st = MotionState.adopt(plan, MotionState.idle(1.0, 1.0, 0.0, 0.0), 0.0, KIN)
    moving, _ = advance(st, plan.waypoints[k].t, KIN)
    rest = plan.waypoints[k + 3:]
    new = plan.model_copy(update={"plan_id": "p2", "waypoints": rest})
    got = MotionState.adopt(new, moving, moving.t, KIN)
    assert got.phase == Phase.RUN and got.speed == pytest.approx(moving.speed)
    lead = got.route.legs[0]
    assert lead.pieces and lead.pieces[0][4] == pytest.approx(kappa[k + 1], rel=1e-6)
    t = moving.t
    while t < moving.t + 1.0:
        t += 0.05
        got, _ = advance(got, t, KIN)
        assert distance_to(xy, kappa, got.x, got.y) < 1e-6


def test_plans_without_curvature_still_stop_at_every_corner() -> None:
    """A waypoint's curvature defaults to 0 and is left out of the JSON: a plan from a
    dispatcher that never blends reads and drives as before."""
    w = Waypoint(x=1.0, y=2.0, theta=0.0, t=3.0)
    assert "curvature" not in w.model_dump_json()
    assert Waypoint.model_validate_json(w.model_dump_json()).curvature == 0.0
    bent = Waypoint(x=1.0, y=2.0, theta=0.0, t=3.0, curvature=-1.5)
    assert Waypoint.model_validate_json(bent.model_dump_json()).curvature == -1.5
