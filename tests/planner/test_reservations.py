"""Space-time reservations: holds make crossing paths conflict-free; limits are reported."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.motion import TimedPoint, time_path
from planner.reservations import (
    PathTask,
    ReservationError,
    RobotPath,
    positions,
    resolve,
)
from schemas.config import Kinematics

KIN = Kinematics()
R = 0.36


def _path(rid: str, pts: list[tuple[float, float]], t0: float = 0.0, theta: float = 0.0,
          tasks: tuple[PathTask, ...] = (), fixed_until: int = 0) -> RobotPath:
    return RobotPath(rid, tuple(time_path(np.asarray(pts, float), theta, t0, KIN)), tasks, R, KIN,
                     fixed_until)


def _min_gap(a: RobotPath | tuple, b: RobotPath | tuple) -> float:
    wa = a.waypoints if isinstance(a, RobotPath) else a
    wb = b.waypoints if isinstance(b, RobotPath) else b
    t = np.arange(0.0, max(wa[-1].t, wb[-1].t) + 5.0, 0.02)
    return float(np.hypot(*(positions(wa, t, KIN) - positions(wb, t, KIN)).T).min())


def test_crossing_paths_get_a_hold_and_never_touch() -> None:
    """Two robots crossing at one point: the lower-priority one waits, then they stay apart."""
    a = _path("a", [(0, 5), (5, 5), (10, 5)])
    b = _path("b", [(5, 0), (5, 5), (5, 10)], theta=math.pi / 2)
    assert _min_gap(a, b) < 2 * R  # they would collide as planned
    res = resolve([a, b])
    assert res.unresolved == () and res.waits >= 1
    ra, rb = res.paths["a"], res.paths["b"]
    assert ra.waypoints == a.waypoints and ra.waits == 0  # the first robot is untouched
    assert rb.delay > 0
    assert _min_gap(ra.waypoints, rb.waypoints) >= 2 * R + 0.1 - 0.05
    # The hold is a repeated point with a later time (the Plan semantics).
    same = [(p, q) for p, q in zip(rb.waypoints, rb.waypoints[1:], strict=False)
            if (p.x, p.y) == (q.x, q.y)]
    assert any(q.t > p.t for p, q in same)


def test_disjoint_paths_are_left_alone() -> None:
    """Paths that never come close are returned as they were."""
    a = _path("a", [(0, 0), (5, 0)])
    b = _path("b", [(0, 8), (5, 8)])
    res = resolve([a, b])
    assert res.waits == 0 and res.paths["b"].waypoints == b.waypoints


def test_service_holds_keep_their_rule_after_a_delay() -> None:
    """A task behind an inserted hold still starts at max(arrival, earliest) and lasts its time."""
    a = _path("a", [(0, 5), (5, 5), (10, 5)])
    pts = [(5, 0), (5, 5), (5, 10), (5, 10)]
    tp = time_path(np.asarray(pts[:3], float), math.pi / 2, 0.0, KIN)
    end = tp[-1]
    wps = (*tp, type(end)(end.x, end.y, end.theta, end.t + 3.0))
    b = RobotPath("b", wps, (PathTask(2, 0.0, 3.0),), R, KIN)
    res = resolve([a, b])
    rb = res.paths["b"]
    k = rb.task_indices[0]
    assert rb.task_arrivals[0] > end.t  # delayed by the hold
    assert rb.waypoints[k + 1].t == pytest.approx(rb.waypoints[k].t + 3.0)


def test_committed_prefix_keeps_its_times() -> None:
    """Waypoints up to fixed_until are never re-timed, holds go after them."""
    a = _path("a", [(0, 5), (5, 5), (10, 5)])
    b = _path("b", [(5, 1), (5, 2), (5, 5), (5, 10)], theta=math.pi / 2, fixed_until=1)
    res = resolve([a, b])
    rb = res.paths["b"]
    assert rb.waypoints[:2] == b.waypoints[:2]
    assert res.unresolved == () and _min_gap(a, rb.waypoints) >= 2 * R


def test_head_on_in_a_corridor_is_reported_unresolved() -> None:
    """A robot driving through the other's start cannot be avoided by waiting: reported."""
    a = _path("a", [(0, 0), (10, 0)])
    b = _path("b", [(5, 0), (5, 5)], t0=20.0, theta=math.pi / 2)  # stands in a's way at first
    res = resolve([a, b])
    assert len(res.unresolved) == 1
    u = res.unresolved[0]
    assert u.robot_id == "b" and u.other == "a" and "hold" in u.reason


def test_parked_robot_in_the_way_is_reported() -> None:
    """A higher-priority robot parked on the path for good is a conflict waits cannot fix."""
    a = _path("a", [(0, 0), (5, 0)])  # ends at (5, 0) and stays
    b = _path("b", [(5, -5), (5, 5)], t0=20.0, theta=math.pi / 2)
    res = resolve([a, b])
    assert [u.reason for u in res.unresolved] == ["a is parked in the way"]


def test_bad_paths_are_refused_naming_the_robot() -> None:
    """Times going backwards or a task index off the path raise ReservationError."""
    a = _path("a", [(0, 0), (5, 0)])
    back = RobotPath("b", (a.waypoints[1], a.waypoints[0]), (), R, KIN)
    with pytest.raises(ReservationError, match="robot 'b': waypoint 1"):
        resolve([back])
    off = RobotPath("c", a.waypoints, (PathTask(9, 0.0, 0.0),), R, KIN)
    with pytest.raises(ReservationError, match=r"robot 'c': tasks\[0\].waypoint_index 9"):
        resolve([off])
    with pytest.raises(ReservationError, match="repeated"):
        resolve([a, a])


def test_many_random_crossings_end_conflict_free_or_reported() -> None:
    """Random lattice paths for four robots: every pair apart, or the conflict is reported."""
    rng = np.random.default_rng(3)
    for _ in range(5):
        paths = []
        for i in range(4):
            pts = [tuple(rng.integers(0, 20, 2) * 0.5 + 0.5)]
            for _ in range(3):
                x, y = pts[-1]
                if rng.random() < 0.5:
                    pts.append((float(rng.integers(0, 20) * 0.5 + 0.5), y))
                else:
                    pts.append((x, float(rng.integers(0, 20) * 0.5 + 0.5)))
            paths.append(_path(f"r{i}", pts, t0=float(i)))
        res = resolve(paths)
        bad = {u.robot_id for u in res.unresolved}
        ids = [p.robot_id for p in paths]
        for i, x in enumerate(ids):
            for y in ids[i + 1:]:
                if x in bad or y in bad:
                    continue
                gap = _min_gap(res.paths[x].waypoints, res.paths[y].waypoints)
                assert gap >= 2 * R + 0.1 - 0.1, (x, y, gap)


def test_two_settled_paths_are_not_checked_against_each_other() -> None:
    """Paths reserved as they were last run (`settled`) were checked against each other
    then: a head-on pair of them is left alone (no hold, nothing unresolved), while a
    path that changed is still checked against both."""
    kin = Kinematics()

    def straight(rid: str, x0: float, x1: float, y: float = 0.0, settled: bool = False
                 ) -> RobotPath:
        wps = tuple(time_path(np.asarray([[x0, y], [x1, y]]), 0.0 if x1 > x0 else math.pi,
                              0.0, kin))
        return RobotPath(rid, wps, (), 0.4, kin, fixed_until=len(wps) - 1 if settled else 0,
                         settled=settled)

    a, b = straight("a", 0.0, 10.0, settled=True), straight("b", 10.0, 0.0, settled=True)
    res = resolve([a, b])
    assert res.unresolved == () and res.waits == 0
    c = straight("c", 5.0, 5.0 + 1e-3, y=0.0)  # stands in the middle of both
    res = resolve([a, b, c])
    assert {u.robot_id for u in res.unresolved} == {"c"}


def _curved(rid: str, corners: list[tuple[float, float]], theta: float,
            t0: float = 0.0) -> RobotPath:
    from tests.curves import blended_plan

    plan = blended_plan(rid, corners, theta, t0, KIN)
    wps = tuple(TimedPoint(w.x, w.y, w.theta, w.t, curvature=w.curvature)
                for w in plan.waypoints)
    return RobotPath(rid, wps, (), R, KIN)


def _driven(wps: tuple[TimedPoint, ...], times: np.ndarray) -> np.ndarray:
    """Where an agent is at `times` driving `wps` as a plan (curves exact)."""
    from robot_agent.kinematics import MotionState, advance
    from schemas.robot import Plan, Waypoint

    plan = Plan(robot_id="x", plan_id="p", revision=0, tasks=[], stamp=0.0, waypoints=[
        Waypoint(x=p.x, y=p.y, theta=p.theta, t=p.t, curvature=p.curvature) for p in wps])
    st = MotionState.adopt(plan, MotionState.idle(wps[0].x, wps[0].y, wps[0].theta, 0.0),
                           0.0, KIN)
    out = []
    for t in times:
        st, _ = advance(st, float(t), KIN)
        out.append((st.x, st.y))
    return np.asarray(out)


def test_curved_paths_crossing_are_reserved_on_their_sweep() -> None:
    """Two blended paths whose arcs cross: the reservations see the arcs (not the corners
    they replace), hold the second robot, and the plans as agents drive them (exact arcs,
    curve speed profiles, the hold mid-path) never bring the robots' bounding circles
    together; the held path keeps its curvature and is re-timed by the curve model."""
    a = _curved("a", [(1.0, 5.0), (5.0, 5.0), (5.0, 9.0)], 0.0)
    b = _curved("b", [(2.0, 8.0), (4.5, 5.5), (8.0, 5.5)], -math.pi / 4, t0=0.3)
    res = resolve([a, b])
    assert res.unresolved == () and res.waits >= 1
    ra, rb = res.paths["a"], res.paths["b"]
    assert ra.waypoints == a.waypoints
    bent = [p for p in rb.waypoints if p.curvature != 0.0]
    assert len(bent) == sum(p.curvature != 0.0 for p in b.waypoints)
    times = np.arange(0.0, max(ra.waypoints[-1].t, rb.waypoints[-1].t) + 1.0, 0.02)
    before = np.hypot(*(_driven(a.waypoints, times) - _driven(b.waypoints, times)).T).min()
    assert before < 2 * R  # as planned, they would meet on the arcs
    gap = np.hypot(*(_driven(ra.waypoints, times) - _driven(rb.waypoints, times)).T)
    assert gap.min() >= 2 * R + 0.1 - 0.05
