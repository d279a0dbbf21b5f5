"""Space-time reservations: make the robots' timed paths conflict-free by inserting waits.

Method: prioritised planning with waits (Erdmann & Lozano-Perez 1987; Silver's
cooperative A* without the search). Robots are taken in priority order; each
robot's timed path, built by the motion model (`planner.motion`: turn in place,
then rest-to-rest runs, straight or, on blended plans, through arcs), is checked
against the reservations of every robot before it: positions are sampled every
`dt` fleet seconds, each robot is
its footprint's bounding circle, and two robots conflict when their centres come
closer than the sum of the radii plus `margin`. A conflict is resolved by making
the lower-priority robot hold at the last point it stood at (or passed) before
the contested stretch until the other robot has cleared it; if the robot would
then be in the way while it holds, the hold moves one point further back. The
robot's path is re-timed after every inserted wait (services keep their
`max(arrival, earliest) + service_time` rule), and the check starts again. A
robot after its last waypoint stays parked there, and is reserved as such.

The geometry of the paths is not changed: no re-routing. That keeps the
planner's task sequence and its distance/turn objectives intact, and leaves the
remaining hard cases to the agents' own conflict prediction (they stop and ask
for a replan). Known limits, which callers must expect as `unresolved`:

* prioritised planning is incomplete: a lower-priority robot may have no
  waiting schedule at all (the classic case: a head-on swap in a one-lane
  corridor, or a higher-priority robot that parks on, or drives through, the
  point the lower one stands at when the plan starts);
* a robot parked at the end of its path cannot get out of the way of a
  later-moving higher-priority robot;
* holds are inserted only after a path's committed prefix (`fixed_until`), so a
  conflict inside it cannot be repaired;
* waits delay the tasks behind them, possibly past their windows; the re-timed
  task arrivals are returned so the caller can see which are now late;
* sampling every `dt` can miss a touch shorter than dt (at 1 m/s and dt = 0.1 s,
  5 cm of travel; keep `margin` above that), and positions between two lattice
  points are interpolated linearly once the turn is done, so `margin` also
  covers the trapezoid's deviation from constant speed there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from planner.errors import PlannerError
from planner.motion import SAME_POINT, TimedPoint, move_shape, rotation_time, time_path
from schemas.config import Kinematics


class ReservationError(PlannerError):
    """A path handed to the reservation table is malformed (names robot and waypoint)."""


@dataclass(frozen=True)
class PathTask:
    """A task on a path: its arrival waypoint, and what holds the robot there."""

    waypoint_index: int
    earliest: float
    service_time: float


@dataclass(frozen=True)
class RobotPath:
    """A robot's timed path as planned, before reservations.

    Waypoints 0..fixed_until are committed (the robot is already driving them):
    they keep their times and no hold is inserted before the last of them.
    """

    robot_id: str
    waypoints: tuple[TimedPoint, ...]
    tasks: tuple[PathTask, ...]
    radius: float
    kinematics: Kinematics
    fixed_until: int = 0
    settled: bool = False
    """Reserved as it was last time (a plan the robot drives, unchanged): not checked
    against other settled paths, which were checked against it then. A fleet where
    one robot's plan changes then costs one robot's checks, not every pair's."""


@dataclass(frozen=True)
class ResolvedPath:
    robot_id: str
    waypoints: tuple[TimedPoint, ...]
    task_indices: tuple[int, ...]
    """New arrival waypoint index of each input task, in input order."""
    task_arrivals: tuple[float, ...]
    waits: int
    delay: float
    """Seconds the path's end moved later because of the inserted holds."""


@dataclass(frozen=True)
class Unresolved:
    robot_id: str
    other: str
    t: float
    x: float
    y: float
    reason: str
    parked: bool = False
    """`other` stands there for good (after its last waypoint): it must be moved."""


@dataclass(frozen=True)
class ReservationResult:
    paths: dict[str, ResolvedPath]
    unresolved: tuple[Unresolved, ...] = ()
    waits: int = 0


@dataclass
class _Timed:
    """A path being re-timed: groups of same-point waypoints, extra holds per group."""

    path: RobotPath
    groups: list[list[int]]
    task_of: dict[int, PathTask]
    last_fixed: int  # groups 0..last_fixed keep their times (-1: none)
    holds: dict[int, float] = field(default_factory=dict)  # group -> leave no earlier than

    def retime(self) -> tuple[list[TimedPoint], list[int], list[int]]:
        """(waypoints, new index per original waypoint, group of each new waypoint)."""
        wps = self.path.waypoints
        kin = self.path.kinematics
        out: list[TimedPoint] = []
        new_index = [0] * len(wps)
        group_of: list[int] = []
        n = len(self.groups)
        stops = [g for g in range(n)
                 if g in (0, n - 1, self.last_fixed) or len(self.groups[g]) > 1
                 or g in self.holds]
        depart = 0.0
        theta = wps[0].theta
        for si, g in enumerate(stops):
            if g <= self.last_fixed:
                # Committed: times as given.
                for gi in range(stops[si - 1] + 1 if si else 0, g + 1):
                    for i in self.groups[gi]:
                        new_index[i] = len(out)
                        out.append(wps[i])
                        group_of.append(gi)
                last = wps[self.groups[g][-1]]
                depart, theta = last.t, last.theta
                if g in self.holds and self.holds[g] > depart:
                    out.append(TimedPoint(last.x, last.y, last.theta, self.holds[g]))
                    group_of.append(g)
                    depart = self.holds[g]
                continue
            if si == 0:
                arrive_t, arrive_th = wps[0].t, wps[0].theta
            else:
                prev = stops[si - 1]
                firsts = [wps[self.groups[k][0]] for k in range(prev, g + 1)]
                xy = np.asarray([(p.x, p.y) for p in firsts])
                timed = time_path(xy, theta, depart, kin,
                                  curvature=np.asarray([p.curvature for p in firsts]))
                for k, tp in zip(range(prev + 1, g), timed[1:-1], strict=True):
                    i = self.groups[k][0]
                    new_index[i] = len(out)
                    out.append(TimedPoint(wps[i].x, wps[i].y, tp.theta, tp.t,
                                          curvature=wps[i].curvature))
                    group_of.append(k)
                arrive_t, arrive_th = timed[-1].t, timed[-1].theta
            t = arrive_t
            for j, i in enumerate(self.groups[g]):
                if j > 0:
                    before = self.groups[g][j - 1]
                    task = self.task_of.get(before)
                    if task is not None:
                        t = max(t, task.earliest) + task.service_time
                    else:
                        t = max(t, wps[i].t)  # an absolute hold (a ready time)
                new_index[i] = len(out)
                out.append(TimedPoint(wps[i].x, wps[i].y, arrive_th, t,
                                      curvature=wps[i].curvature if j == 0 and si else 0.0))
                group_of.append(g)
            hold = self.holds.get(g)
            if hold is not None and hold > t:
                out.append(TimedPoint(wps[self.groups[g][0]].x, wps[self.groups[g][0]].y,
                                      arrive_th, hold))
                group_of.append(g)
                t = hold
            depart, theta = t, arrive_th
        return out, new_index, group_of


def _groups(wps: Sequence[TimedPoint]) -> list[list[int]]:
    groups: list[list[int]] = []
    for i, p in enumerate(wps):
        if groups:
            q = wps[groups[-1][-1]]
            if math.hypot(p.x - q.x, p.y - q.y) <= SAME_POINT:
                groups[-1].append(i)
                continue
        groups.append([i])
    return groups


def _check(path: RobotPath) -> None:
    if not path.waypoints:
        raise ReservationError(f"robot {path.robot_id!r}: path has no waypoints")
    for i in range(1, len(path.waypoints)):
        if path.waypoints[i].t < path.waypoints[i - 1].t - 1e-9:
            raise ReservationError(
                f"robot {path.robot_id!r}: waypoint {i} time {path.waypoints[i].t:g} is "
                f"before waypoint {i - 1}'s {path.waypoints[i - 1].t:g}")
    for k, task in enumerate(path.tasks):
        if not 0 <= task.waypoint_index < len(path.waypoints):
            raise ReservationError(
                f"robot {path.robot_id!r}: tasks[{k}].waypoint_index {task.waypoint_index} "
                f"outside 0..{len(path.waypoints) - 1}")


def spin_time(p: TimedPoint, q: TimedPoint, kin: Kinematics) -> float:
    """Seconds the robot turns in place at p before it drives to q: to q's heading for a
    straight move, to the arc's start tangent for a curved one (0 where they meet)."""
    if q.curvature == 0.0:
        return rotation_time(q.theta - p.theta, kin)
    start = move_shape(p.x, p.y, q.x, q.y, q.curvature)[0]
    return rotation_time(start - p.theta, kin)


def knots(wps: Sequence[TimedPoint], kin: Kinematics) -> tuple[np.ndarray, np.ndarray,
                                                                 np.ndarray]:
    """(t, x, y) knots for interpolating a path: the robot turns in place before each run.

    A curved move is sampled by its waypoints (planner.blending keeps the chord between
    two of them within SAGITTA_M of the arc, inside the reservation margin), so the
    interpolated centres sweep the arc, and the bounding circle about them the
    footprint at any heading: the swept footprint of the curve."""
    ts: list[float] = []
    xs: list[float] = []
    ys: list[float] = []
    for i, p in enumerate(wps):
        ts.append(p.t)
        xs.append(p.x)
        ys.append(p.y)
        if i + 1 < len(wps):
            q = wps[i + 1]
            if math.hypot(q.x - p.x, q.y - p.y) > SAME_POINT:
                turn = spin_time(p, q, kin)
                if turn > 1e-9:
                    ts.append(min(p.t + turn, q.t))
                    xs.append(p.x)
                    ys.append(p.y)
    return np.asarray(ts), np.asarray(xs), np.asarray(ys)


def positions(wps: Sequence[TimedPoint], times: np.ndarray, kin: Kinematics) -> np.ndarray:
    """(n, 2) positions at `times`; before the start at the first point, after the end parked."""
    t, x, y = knots(wps, kin)
    return np.stack([np.interp(times, t, x), np.interp(times, t, y)], axis=1)


def resolve(paths: Sequence[RobotPath], margin: float = 0.1, dt: float = 0.1,
            max_waits: int = 60, max_delay: float = 120.0) -> ReservationResult:
    """Make `paths` (highest priority first) conflict-free with holds; see the module doc."""
    for p in paths:
        _check(p)
    ids = [p.robot_id for p in paths]
    if len(set(ids)) != len(ids):
        raise ReservationError(f"robot ids repeated in {ids}")
    t0 = min(p.waypoints[0].t for p in paths) if paths else 0.0
    out: dict[str, ResolvedPath] = {}
    unresolved: list[Unresolved] = []
    reserved: list[_Reserved] = []
    unsettled = False  # some reserved path is not settled
    total_waits = 0
    for path in paths:
        groups = _groups(path.waypoints)
        g_of = {i: g for g, grp in enumerate(groups) for i in grp}
        fixed_group = g_of[min(max(path.fixed_until, 0), len(path.waypoints) - 1)]
        last_fixed = fixed_group if path.fixed_until > 0 else -1
        timed = _Timed(path, groups, {t.waypoint_index: t for t in path.tasks}, last_fixed)
        wps, new_index, group_of = timed.retime()
        base_end = wps[-1].t
        fixed_t = path.waypoints[path.fixed_until].t if path.fixed_until > 0 else t0
        waits = 0
        # A settled path meets only settled ones so far: nothing to check (they come first).
        while reserved and not (path.settled and not unsettled):
            c = _first_conflict(path, wps, reserved, margin, dt, t0, fixed_t)
            if c is None:
                break
            other, tc, te, static_other = c
            pos = positions(wps, np.asarray([tc]), path.kinematics)[0]
            why = ""
            g = _hold_group(wps, group_of, tc, path.kinematics)
            if static_other:
                why = f"{other} is parked in the way"
            elif g is None or g < max(last_fixed, 0):
                why = "no point to hold at after the committed prefix"
            elif waits >= max_waits or wps[-1].t - base_end > max_delay:
                why = f"gave up after {waits} holds ({wps[-1].t - base_end:.1f} s of delay)"
            if why:
                unresolved.append(Unresolved(path.robot_id, other, tc, float(pos[0]),
                                             float(pos[1]), why, static_other))
                break
            assert g is not None
            depart = max(w.t for w, k in zip(wps, group_of, strict=True) if k == g)
            timed.holds[g] = max(timed.holds.get(g, depart), depart) + (te - tc) + dt
            waits += 1
            wps, new_index, group_of = timed.retime()
        total_waits += waits
        idx = tuple(new_index[t.waypoint_index] for t in path.tasks)
        out[path.robot_id] = ResolvedPath(
            path.robot_id, tuple(wps), idx, tuple(wps[i].t for i in idx), waits,
            max(0.0, wps[-1].t - base_end))
        reserved.append(_Reserved.of(path, wps))
        unsettled = unsettled or not path.settled
    return ReservationResult(out, tuple(unresolved), total_waits)


def _hold_group(wps: Sequence[TimedPoint], group_of: Sequence[int], tc: float,
                kin: Kinematics) -> int | None:
    """The group to hold at: the one the robot last left before `tc`.

    If the robot is standing still at `tc` (holding, turning in place or parked),
    it is in the way where it stands, so the group before: it then arrives later.
    """
    last = None
    for i, w in enumerate(wps):
        if w.t > tc:
            break
        last = i
    if last is None:
        return None
    g = group_of[last]
    if last + 1 == len(wps) or group_of[last + 1] == g:
        standing = True
    else:
        standing = tc < wps[last].t + spin_time(wps[last], wps[last + 1], kin)
    if standing:
        return g - 1 if g > 0 else None
    return g


@dataclass(frozen=True)
class _Reserved:
    """A path reserved so far, with its interpolation knots and bounding box computed
    once: a 200-robot run checked each new path against every reserved one, rebuilding
    each one's knots every time (3.6 s of a 7 s quick run, profiled)."""

    path: RobotPath
    wps: list[TimedPoint]
    knots: tuple[np.ndarray, np.ndarray, np.ndarray]
    box: tuple[float, float, float, float]

    @classmethod
    def of(cls, path: RobotPath, wps: list[TimedPoint]) -> _Reserved:
        k = knots(wps, path.kinematics)
        return cls(path, wps, k, _box(k))


def _box(k: tuple[np.ndarray, np.ndarray, np.ndarray]) -> tuple[float, float, float, float]:
    _, x, y = k
    return float(x.min()), float(y.min()), float(x.max()), float(y.max())


def _apart(a: tuple[float, float, float, float], b: tuple[float, float, float, float],
           reach: float) -> bool:
    """Boxes farther apart than `reach` along x or y: no two points of them are nearer."""
    return a[0] - b[2] > reach or b[0] - a[2] > reach or a[1] - b[3] > reach \
        or b[1] - a[3] > reach


def _first_conflict(path: RobotPath, wps: list[TimedPoint], reserved: list[_Reserved],
                    margin: float, dt: float, t0: float, fixed_t: float
                    ) -> tuple[str, float, float, bool] | None:
    """(other robot, first conflict time, its end, other parked for good) or None."""
    t_end = max([wps[-1].t] + [r.wps[-1].t for r in reserved]) + 2 * dt
    start = max(t0, fixed_t)
    times = np.arange(start, t_end + dt, dt)
    mk = knots(wps, path.kinematics)
    box = _box(mk)
    mine: np.ndarray | None = None
    best: tuple[str, float, float, bool] | None = None
    for r in reserved:
        other, owps = r.path, r.wps
        if path.settled and other.settled:
            continue
        reach = path.radius + other.radius + margin
        if _apart(box, r.box, reach):
            continue  # never near each other, whenever
        if mine is None:
            mine = np.stack([np.interp(times, mk[0], mk[1]), np.interp(times, mk[0], mk[2])],
                            axis=1)
        t, x, y = r.knots
        theirs = np.stack([np.interp(times, t, x), np.interp(times, t, y)], axis=1)
        gap = np.hypot(*(mine - theirs).T) - reach
        bad = np.flatnonzero(gap < 0)
        if bad.size == 0:
            continue
        c = int(bad[0])
        if best is not None and times[c] >= best[1]:
            continue
        ok_after = np.flatnonzero(gap[c:] >= 0)
        e = c + int(ok_after[0]) if ok_after.size else len(times) - 1
        parked = bool(times[c] >= owps[-1].t)
        best = (other.robot_id, float(times[c]), float(times[e]), parked)
    return best


__all__ = [
    "PathTask", "ReservationError", "ReservationResult", "ResolvedPath", "RobotPath",
    "Unresolved", "knots", "positions", "resolve", "spin_time",
]
