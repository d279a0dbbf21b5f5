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
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from planner.motion import SAME_POINT, turning_angle, wrap_angle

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


def path_metrics(xy: ArrayLike, turn_threshold: float, min_step: float = MIN_STEP) -> PathMetrics:
    """Metrics of the polyline `xy` (N, 2); `turn_threshold` in rad for f3.

    `min_step` > 0 resamples a recorded trajectory first (see TRAJECTORY_STEP);
    the length is always that of the raw polyline.
    """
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
) -> FleetMetrics:
    """Combine per-robot paths and task outcomes into the paper's fleet metrics.

    `min_step`: pass TRAJECTORY_STEP for trajectories sampled from a log.
    """
    paths = [np.asarray(p, dtype=float).reshape(-1, 2) for p in paths]
    per = [path_metrics(p, turn_threshold, min_step) for p in paths]
    kappas: list[np.ndarray] = []
    turning: list[np.ndarray] = []
    for p in paths:
        pts = dedupe(dedupe(p), min_step)
        ang = turning_angles(pts)
        if len(ang):
            seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
            kappas.append(ang / np.maximum(0.5 * (seg[:-1] + seg[1:]), MIN_STEP))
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
    "TRAJECTORY_STEP", "FleetMetrics", "PathMetrics", "TaskOutcome", "angle_between", "dedupe",
    "fleet_metrics", "path_metrics", "turning_angles",
]
