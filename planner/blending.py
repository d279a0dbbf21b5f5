"""Corner blending of shortcut legs (issue 20, stage 2: `[roadmap] smoothing = "blend"`).

A shortcut leg (planner.smoothing) is a polyline the robot drives stop-turn-go. The
blend rounds each corner into a circular arc tangent to both its segments, so the
robot drives through it without stopping (planner.motion's curve model: the speed
on an arc is capped by the yaw-rate and lateral-acceleration limits). A corner of
deflection d takes the largest radius r, from the one at which the arc is driven at
full speed down to 1 / `Kinematics.max_curvature`, whose tangent length r tan(|d|/2)
fits on both segments and whose arc is clear (a corner so gentle that even the
full-speed arc would reach less than MIN_TANGENT_M takes the wider arc that reaches
that far); a corner no arc fits (a hairpin, short segments) is still turned in
place. The first and last points, and so the headings the leg leaves and arrives
with, are the shortcut's.

Tangent lengths: a corner may take all of a segment that ends at the leg's start or
end, and of a segment shared with the next corner all but what that corner needs
at the tightest radius (up to half), after what the corner before it took.

Clearance, as planner.smoothing proves its segments: the straight parts left are
pieces of the shortcut's segments, which are clear for the roadmap's disc; every
arc is sampled at most `ShortcutGrid.step` apart along its length, and each sample
must lie in a free cell of the same inflated grid, so the disc about every point of
the arc is free, and the footprint at any heading lies in that disc. The arc's
samples in the output (its waypoints) are at most `ARC_STEP_RAD` apart and close
enough that the chord between two of them stays within `SAGITTA_M` of the arc: what
reads the path as a polyline (reservations, lead points, views) is off by no more.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

import planner.jitable  # noqa: F401  (registers move_point and turning_angle with numba)
from planner.motion import HEADING_EPS, move_point, turning_angle
from planner.smoothing import ShortcutGrid
from schemas.config import Kinematics

ARC_STEP_RAD = 0.2  # the most an arc turns between two of its waypoints
SAGITTA_M = 0.01  # the most a chord between two of an arc's waypoints is off the arc
N_RADII = 6  # radii tried per corner, from the full-speed one down to the tightest
SAME_M = 1e-9  # consecutive output points nearer than this are one
# A corner's arc reaches at least this far along its segments: a gentler corner takes a
# wider arc (driven at full speed) rather than tangent points the robot could not tell
# from the vertex (planner.motion.SAME_PLACE, 1 mm, is one stop to it).
MIN_TANGENT_M = 0.02


def radii(kin: Kinematics) -> tuple[float, float]:
    """(tightest, full-speed) corner radius of `kin`: 1 / max_curvature, and the radius on
    which both the yaw-rate and the lateral-acceleration limits allow max_speed."""
    r_min = 1.0 / kin.max_curvature
    v = kin.max_speed
    return r_min, max(r_min, v / kin.rotation_rate, v * v / kin.max_lateral_accel)


@nb.njit(cache=True)
def arc_clear(blocked: np.ndarray, x0: float, y0: float, res: float, step: float, ax: float,
              ay: float, h0: float, kappa: float, length: float) -> bool:  # pragma: no cover
    """Every sample of the arc (both ends included, at most `step` apart along it) is in a
    free cell of `blocked` (planner.smoothing's inflated grid)."""
    rows, cols = blocked.shape
    n = int(math.ceil(length / step)) + 1
    for k in range(n + 1):
        x, y, _ = move_point(ax, ay, h0, kappa, length * k / n)
        r = int(math.floor((y - y0) / res))
        c = int(math.floor((x - x0) / res))
        if r < 0 or c < 0 or r >= rows or c >= cols or blocked[r, c]:
            return False
    return True


@nb.njit(cache=True)
def _corner_radii(pts: np.ndarray, blocked: np.ndarray, x0: float, y0: float, res: float,
                  step: float, r_min: float, r_fast: float) -> np.ndarray:  # pragma: no cover
    """Radius of each vertex's arc (0: turned in place, or no corner), as the module says."""
    n = pts.shape[0]
    seg = np.empty(n - 1)
    h = np.empty(n - 1)
    for k in range(n - 1):
        dx, dy = pts[k + 1, 0] - pts[k, 0], pts[k + 1, 1] - pts[k, 1]
        seg[k], h[k] = math.hypot(dx, dy), math.atan2(dy, dx)
    defl = np.zeros(n)
    for i in range(1, n - 1):
        defl[i] = turning_angle(h[i] - h[i - 1])
    out = np.zeros(n)
    used = 0.0  # tangent length the previous corner took on the segment into this one
    for i in range(1, n - 1):
        d = abs(defl[i])
        if d <= HEADING_EPS or d >= math.pi - HEADING_EPS:
            used = 0.0
            continue
        half = math.tan(d / 2.0)
        room_in = seg[i - 1] - used
        room_out = seg[i]
        if i + 1 < n - 1 and HEADING_EPS < abs(defl[i + 1]) < math.pi - HEADING_EPS:
            room_out -= min(r_min * math.tan(abs(defl[i + 1]) / 2.0), seg[i] / 2.0)
        used = 0.0
        wide = MIN_TANGENT_M / half  # the radius whose arc reaches MIN_TANGENT_M
        for q in range(-1, N_RADII):
            if q < 0:
                if wide <= r_fast:
                    continue
                r = wide
            else:
                r = r_fast * (r_min / r_fast) ** (q / (N_RADII - 1))
            t = r * half
            if t > room_in or t > room_out or t < MIN_TANGENT_M * (1.0 - 1e-9):
                continue
            ax = pts[i, 0] - t * math.cos(h[i - 1])
            ay = pts[i, 1] - t * math.sin(h[i - 1])
            if arc_clear(blocked, x0, y0, res, step, ax, ay, h[i - 1],
                         math.copysign(1.0 / r, defl[i]), r * d):
                out[i], used = r, t
                break
    return out


@nb.njit(cache=True)
def _parts(turn: float, r: float) -> int:  # pragma: no cover
    """Moves an arc of radius r turning `turn` is cut into (ARC_STEP_RAD, SAGITTA_M)."""
    dphi = min(ARC_STEP_RAD, 2.0 * math.acos(max(1.0 - SAGITTA_M / r, -1.0)))
    return max(1, int(math.ceil(turn / dphi)))


@nb.njit(cache=True)
def blend_polyline(pts: np.ndarray, blocked: np.ndarray, x0: float, y0: float, res: float,
                   step: float, r_min: float,
                   r_fast: float) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
    """(points, curvature of the move into each) of `pts` with its corners blended (module
    docstring); first and last points exact."""
    n = pts.shape[0]
    if n < 3:
        return pts.copy(), np.zeros(n)
    rad = _corner_radii(pts, blocked, x0, y0, res, step, r_min, r_fast)
    cap = n
    for i in range(1, n - 1):
        if rad[i] > 0.0:
            cap += 1 + _parts(math.pi, rad[i])
    xy = np.empty((cap, 2))
    kap = np.zeros(cap)
    xy[0, 0], xy[0, 1] = pts[0, 0], pts[0, 1]
    m = 1
    for i in range(1, n - 1):
        r = rad[i]
        if r == 0.0:
            xy[m, 0], xy[m, 1] = pts[i, 0], pts[i, 1]
            m += 1
            continue
        hin = math.atan2(pts[i, 1] - pts[i - 1, 1], pts[i, 0] - pts[i - 1, 0])
        hout = math.atan2(pts[i + 1, 1] - pts[i, 1], pts[i + 1, 0] - pts[i, 0])
        d = turning_angle(hout - hin)
        t = r * math.tan(abs(d) / 2.0)
        ax, ay = pts[i, 0] - t * math.cos(hin), pts[i, 1] - t * math.sin(hin)
        bx, by = pts[i, 0] + t * math.cos(hout), pts[i, 1] + t * math.sin(hout)
        if math.hypot(ax - xy[m - 1, 0], ay - xy[m - 1, 1]) > SAME_M:
            xy[m, 0], xy[m, 1] = ax, ay
            m += 1
        parts = _parts(abs(d), r)
        k = math.copysign(1.0 / r, d)
        for q in range(1, parts + 1):
            if q == parts:
                xy[m, 0], xy[m, 1] = bx, by
            else:
                px, py, _ = move_point(ax, ay, hin, k, r * abs(d) * q / parts)
                xy[m, 0], xy[m, 1] = px, py
            kap[m] = k
            m += 1
    last = pts[n - 1]
    if math.hypot(last[0] - xy[m - 1, 0], last[1] - xy[m - 1, 1]) > SAME_M:
        m += 1
    xy[m - 1, 0], xy[m - 1, 1] = last[0], last[1]
    return xy[:m].copy(), kap[:m].copy()


def blend(sg: ShortcutGrid, xy: np.ndarray, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
    """`blend_polyline` of the polyline `xy` for a robot of `kin` on `sg` (new arrays)."""
    pts = np.ascontiguousarray(xy, dtype=np.float64).reshape(-1, 2)
    r_min, r_fast = radii(kin)
    return blend_polyline(pts, sg.blocked, sg.x0, sg.y0, sg.resolution, sg.step, r_min, r_fast)


__all__ = ["ARC_STEP_RAD", "N_RADII", "SAGITTA_M", "arc_clear", "blend", "blend_polyline",
           "radii"]
