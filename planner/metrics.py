"""The paper's metrics, one implementation for planner, benchmarks and log analysis.

- f1 path length, eq. (1): sum of Euclidean segment lengths.
- f2 makespan, eq. (2): latest task completion time.
- f3 turning count, eq. (3): vertices whose turning angle exceeds the threshold.
- f4 smoothness, eq. (4): sum |theta_i - theta_{i-1}| over consecutive turning angles.
- Table I "Turning (rad)": mean absolute turning angle per vertex where the path turns;
  we also keep the total turned angle.
- Table I "Smoothness (rad)": standard deviation of the discrete path curvature.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from planner.motion import HEADING_EPS, SAME_POINT, move_shape, turning_angle, wrap_angle

MIN_STEP = SAME_POINT  # m; consecutive points closer than this are one point (waits, repeats)
# Recorded trajectories are sampled in time: near a stop the samples are millimetres apart,
# and a turning angle over such a step is sensor noise, not path shape. Analysis of logs
# resamples with this spacing before computing angles and curvature.
TRAJECTORY_STEP = 0.05  # m


@dataclass(frozen=True)
class PathMetrics:
    """Geometric metrics of one path."""

    length: float  # f1, m
    turns: int  # f3, count over threshold
    turning_rad: float  # total |turn angle|, rad
    mean_turn_rad: float  # mean |turn angle| over turning vertices, rad
    f4: float  # eq. (4), rad
    curvature_std: float  # std of curvature, rad/m
    n_points: int


def dedupe(xy: ArrayLike, min_step: float = MIN_STEP) -> np.ndarray:
    """Drop points closer than `min_step` to the last kept one (a wait is not a segment).

    The last point is always kept so the path still ends where it ended.
    """
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    if len(pts) < 2:
        return pts
    if min_step <= MIN_STEP:
        keep = np.ones(len(pts), dtype=bool)
        keep[1:] = np.linalg.norm(np.diff(pts, axis=0), axis=1) > MIN_STEP
        return pts[keep]
    kept = [0]
    last = pts[0]
    for i in range(1, len(pts)):
        if float(np.hypot(*(pts[i] - last))) >= min_step:
            kept.append(i)
            last = pts[i]
    if kept[-1] != len(pts) - 1 and float(np.hypot(*(pts[-1] - pts[kept[-1]]))) > MIN_STEP:
        kept.append(len(pts) - 1)
    return pts[kept]


def turning_angles(xy: ArrayLike, min_step: float = MIN_STEP) -> np.ndarray:
    """Signed turning angle at each interior vertex of a polyline (rad, in (-pi, pi])."""
    pts = dedupe(xy, min_step)
    if len(pts) < 3:
        return np.zeros(0)
    d = np.diff(pts, axis=0)
    # math.atan2 (libm), not np.arctan2: numpy 2.4's vectorised one differs from libm in
    # the last bit for about 7 % of inputs, and the leg tables' compiled copy uses libm.
    h = np.fromiter((math.atan2(dy, dx) for dx, dy in d.tolist()), float, len(d))
    return turning_angle(np.diff(h))


def path_metrics(xy: ArrayLike, turn_threshold: float, min_step: float = MIN_STEP,
                 curvature: ArrayLike | None = None) -> PathMetrics:
    """Metrics of the polyline `xy` (N, 2); `turn_threshold` in rad for f3.

    `min_step` > 0 resamples a recorded trajectory first (see TRAJECTORY_STEP);
    the length is always that of the raw polyline. `curvature` (per point, of the move
    into it): the path has arcs, and f1, f3, turning and f4 are its corners'
    (`corner_terms`: a curve counts once, however finely it is sampled); curvature
    std stays that of the sampled points.
    """
    base = _polyline_metrics(xy, turn_threshold, min_step)
    if curvature is None:
        return base
    pts = np.ascontiguousarray(xy, dtype=float).reshape(-1, 2)
    kap = np.ascontiguousarray(curvature, dtype=float).reshape(-1)
    ang = corner_list(pts, kap)
    length = corner_terms(pts, kap, turn_threshold, HEADING_EPS)[0]
    absang = np.abs(ang)
    return PathMetrics(
        length=float(length), turns=int(np.count_nonzero(absang > turn_threshold)),
        turning_rad=float(absang.sum()),
        mean_turn_rad=float(absang.mean()) if len(absang) else 0.0,
        f4=float(np.abs(np.diff(ang)).sum()) if len(ang) > 1 else 0.0,
        curvature_std=base.curvature_std, n_points=base.n_points)


def corner_list(xy: np.ndarray, kappa: np.ndarray) -> np.ndarray:
    """`corner_angles` of a path as an array."""
    out = np.empty(max(len(xy), 1))
    return out[:corner_angles(xy, kappa, HEADING_EPS, out)].copy()


def _polyline_metrics(xy: ArrayLike, turn_threshold: float, min_step: float) -> PathMetrics:
    raw = dedupe(xy)
    pts = dedupe(raw, min_step)
    if len(pts) < 2:
        return PathMetrics(0.0, 0, 0.0, 0.0, 0.0, 0.0, len(pts))
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    ang = turning_angles(pts)
    absang = np.abs(ang)
    turning = absang[absang > 1e-9]
    # Curvature at vertex i: turning angle over the mean of its two segment lengths.
    if len(ang):
        ds = 0.5 * (seg[:-1] + seg[1:])
        kappa = ang / np.maximum(ds, MIN_STEP)
        curv_std = float(np.std(kappa))
    else:
        curv_std = 0.0
    return PathMetrics(
        length=float(np.linalg.norm(np.diff(raw, axis=0), axis=1).sum()),
        turns=int(np.count_nonzero(absang > turn_threshold)),
        turning_rad=float(absang.sum()),
        mean_turn_rad=float(turning.mean()) if len(turning) else 0.0,
        f4=float(np.abs(np.diff(ang)).sum()) if len(ang) > 1 else 0.0,
        curvature_std=curv_std,
        n_points=len(pts),
    )


def corner_angles(xy: np.ndarray, kappa: np.ndarray, eps: float, out: np.ndarray) -> int:
    """Signed turning angle of each corner of a path into `out` (len(xy) slots); the count.

    A path's moves are straight or arcs (`kappa[k]`: curvature of the move into point k,
    planner.motion.move_shape). A corner is where the heading turns: a vertex whose
    tangents differ by more than `eps` (a turn in place), or a stretch of arcs turning
    one way joined smoothly (a curve, however finely it is sampled), its angle the
    heading change along it. Straight moves end a curve; moves of at most MIN_STEP are
    skipped. On a polyline (kappa all 0) the corners are its vertices that turn, with
    the turning angles `turning_angles` gives them. Jitable (planner.legs compiles it)."""
    count, acc, prev = 0, 0.0, 0.0
    started = False
    for k in range(1, xy.shape[0]):
        h0, h1, length = move_shape(xy[k - 1, 0], xy[k - 1, 1], xy[k, 0], xy[k, 1], kappa[k])
        if length <= MIN_STEP:
            continue
        d = turning_angle(h0 - prev) if started else 0.0
        phi = turning_angle(h1 - h0) if kappa[k] != 0.0 else 0.0
        # A curve ends at a turn in place, a straight move or a turn the other way.
        if acc != 0.0 and (abs(d) > eps or phi == 0.0 or (phi > 0.0) != (acc > 0.0)):
            out[count] = acc
            count += 1
            acc = 0.0
        if abs(d) > eps:
            out[count] = d
            count += 1
        started, prev = True, h1
        acc += phi
    if acc != 0.0:
        out[count] = acc
        count += 1
    return count


def corner_terms(xy: np.ndarray, kappa: np.ndarray, threshold: float,
                 eps: float) -> tuple[float, int, float, float]:
    """(f1 driven length, f3 corners over `threshold`, total |turn|, f4) of a path of
    straight and arc moves, eqs. (1), (3) and (4) over its corners (`corner_angles`):
    f4 sums |theta_i - theta_{i-1}| over consecutive corners. Jitable."""
    n = xy.shape[0]
    length = 0.0
    for k in range(1, n):
        length += move_shape(xy[k - 1, 0], xy[k - 1, 1], xy[k, 0], xy[k, 1], kappa[k])[2]
    ang = np.empty(max(n, 1))
    m = corner_angles(xy, kappa, eps, ang)
    turns, turned, f4 = 0, 0.0, 0.0
    for i in range(m):
        turned += abs(ang[i])
        if abs(ang[i]) > threshold:
            turns += 1
        if i > 0:
            f4 += abs(ang[i] - ang[i - 1])
    return length, turns, turned, f4


@dataclass(frozen=True)
class TaskOutcome:
    """When a task was reached and finished against its window (fleet seconds)."""

    task_id: str
    earliest: float
    latest: float
    arrival: float | None  # None: never reached (unserved)
    done: float | None

    @property
    def served(self) -> bool:
        return self.arrival is not None

    @property
    def on_time(self) -> bool:
        # Hard windows (sec. II.A): the robot must arrive no later than `latest`;
        # arriving early means waiting until `earliest`, which is on time.
        return self.arrival is not None and self.arrival <= self.latest + 1e-6


@dataclass(frozen=True)
class FleetMetrics:
    """Fleet totals in the paper's reporting units."""

    length: float  # f1 summed over robots, m
    makespan: float  # f2, s from `start`
    turns: int  # f3 summed
    turning_rad: float
    mean_turn_rad: float
    f4: float
    curvature_std: float  # pooled over every robot's vertices
    tasks: int
    served: int
    on_time: int
    completion_pct: float  # % of tasks served inside their windows


def fleet_metrics(
    paths: Iterable[ArrayLike],
    outcomes: Iterable[TaskOutcome],
    turn_threshold: float,
    start: float = 0.0,
    min_step: float = MIN_STEP,
    curvatures: Sequence[ArrayLike | None] | None = None,
) -> FleetMetrics:
    """Combine per-robot paths and task outcomes into the paper's fleet metrics.

    `min_step`: pass TRAJECTORY_STEP for trajectories sampled from a log. `curvatures`:
    per path, its moves' curvature (`path_metrics`), or None for a polyline.
    """
    paths = [np.asarray(p, dtype=float).reshape(-1, 2) for p in paths]
    curv = list(curvatures) if curvatures is not None else [None] * len(paths)
    per = [path_metrics(p, turn_threshold, min_step, c) for p, c in zip(paths, curv, strict=True)]
    kappas: list[np.ndarray] = []
    turning: list[np.ndarray] = []
    for p, c in zip(paths, curv, strict=True):
        pts = dedupe(dedupe(p), min_step)
        ang = turning_angles(pts)
        if len(ang):
            seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
            kappas.append(ang / np.maximum(0.5 * (seg[:-1] + seg[1:]), MIN_STEP))
        if c is not None:
            ang = np.abs(corner_list(np.ascontiguousarray(p), np.asarray(c, dtype=float)))
        if len(ang):
            a = np.abs(ang)
            turning.append(a[a > 1e-9])
    outs = list(outcomes)
    done = [o.done for o in outs if o.done is not None]
    on_time = sum(o.on_time for o in outs)
    allk = np.concatenate(kappas) if kappas else np.zeros(0)
    allt = np.concatenate(turning) if turning else np.zeros(0)
    return FleetMetrics(
        length=sum(m.length for m in per),
        makespan=(max(done) - start) if done else 0.0,
        turns=sum(m.turns for m in per),
        turning_rad=sum(m.turning_rad for m in per),
        mean_turn_rad=float(allt.mean()) if len(allt) else 0.0,
        f4=sum(m.f4 for m in per),
        curvature_std=float(np.std(allk)) if len(allk) else 0.0,
        tasks=len(outs),
        served=sum(o.served for o in outs),
        on_time=on_time,
        completion_pct=100.0 * on_time / len(outs) if outs else 100.0,
    )


def angle_between(a: float, b: float) -> float:
    """Absolute smallest difference between two headings."""
    return abs(wrap_angle(b - a))


__all__ = [
    "TRAJECTORY_STEP", "FleetMetrics", "PathMetrics", "TaskOutcome", "angle_between",
    "corner_angles", "corner_list", "corner_terms", "dedupe", "fleet_metrics", "path_metrics",
    "turning_angles",
]
