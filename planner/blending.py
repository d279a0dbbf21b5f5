"""Corner blending of shortcut legs (issue 20, stage 2: `[roadmap] smoothing = "blend"`).

A shortcut leg (planner.smoothing) is a polyline the robot drives stop-turn-go. The
blend rounds each corner into a circular arc tangent to both its segments, so the
robot drives through it without stopping (planner.motion's curve model: the speed
on an arc is capped by the yaw-rate and lateral-acceleration limits). A corner of
deflection d takes the largest radius r, from the one at which the arc is driven at
full speed down to 1 / `Kinematics.max_curvature`, whose tangent length r tan(|d|/2)
fits on both segments and whose arc is clear (a corner so gentle that even the
full-speed arc would reach less than MIN_TANGENT_M takes the wider arc that reaches
that far). The shortcut's corners hug obstacles (its greedy line of sight keeps the
last vertex that sees far), so an arc on a corner's inside often has no room: such a
corner, when the corner before it is not blended, is tried moved out along its
bisector by `OUTWARD_M`, where both its new segments must be clear. A corner no arc
fits (a hairpin, short segments) is still turned in place. The first and last points
are the shortcut's; the headings the leg leaves and arrives with are, unless a corner
next to an end was moved.

Tangent lengths: a corner may take all of a segment that ends at the leg's start or
end, and of a segment shared with the next corner all but what that corner needs
at the tightest radius (up to half), after what the corner before it took.

Clearance, as planner.smoothing proves its segments: the straight parts left are
pieces of the shortcut's segments, which are clear for the roadmap's disc, or of a
moved corner's segments, checked the same way (`segment_clear`); every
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
from planner.smoothing import ShortcutGrid, segment_clear
from schemas.config import Kinematics

ARC_STEP_RAD = 0.2  # the most an arc turns between two of its waypoints
SAGITTA_M = 0.01  # the most a chord between two of an arc's waypoints is off the arc
N_RADII = 6  # radii tried per corner, from the full-speed one down to the tightest
SAME_M = 1e-9  # consecutive output points nearer than this are one
OUTWARD_M = (0.05, 0.1, 0.15, 0.2, 0.3)  # how far a corner with no room inside is moved out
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
def _fit(ax: float, ay: float, vx: float, vy: float, cx: float, cy: float, used: float,
         keep: float, blocked: np.ndarray, x0: float, y0: float, res: float, step: float,
         r_min: float, r_fast: float) -> tuple[float, float]:  # pragma: no cover
    """(radius, tangent length) of the widest clear arc rounding the corner a-v-c, with
    `used` of a-v taken by the corner before and `keep` of v-c left for the one after;
    (0, 0) when none fits."""
    hin, hout = math.atan2(vy - ay, vx - ax), math.atan2(cy - vy, cx - vx)
    defl = turning_angle(hout - hin)
    d = abs(defl)
    if d <= HEADING_EPS or d >= math.pi - HEADING_EPS:
        return 0.0, 0.0
    half = math.tan(d / 2.0)
    room_in = math.hypot(vx - ax, vy - ay) - used
    room_out = math.hypot(cx - vx, cy - vy) - keep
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
        if arc_clear(blocked, x0, y0, res, step, vx - t * math.cos(hin), vy - t * math.sin(hin),
                     hin, math.copysign(1.0 / r, defl), r * d):
            return r, t
    return 0.0, 0.0


@nb.njit(cache=True)
def _keep(p: np.ndarray, i: int, r_min: float) -> float:  # pragma: no cover
    """What corner i leaves of segment i..i+1 for corner i + 1: that corner's tangent at
    the tightest radius, up to half the segment (none when i + 1 is the last point)."""
    if i + 2 >= p.shape[0]:
        return 0.0
    h0 = math.atan2(p[i + 1, 1] - p[i, 1], p[i + 1, 0] - p[i, 0])
    h1 = math.atan2(p[i + 2, 1] - p[i + 1, 1], p[i + 2, 0] - p[i + 1, 0])
    d = abs(turning_angle(h1 - h0))
    if d <= HEADING_EPS or d >= math.pi - HEADING_EPS:
        return 0.0
    seg = math.hypot(p[i + 1, 0] - p[i, 0], p[i + 1, 1] - p[i, 1])
    return min(r_min * math.tan(d / 2.0), seg / 2.0)


@nb.njit(cache=True)
def _corners(pts: np.ndarray, blocked: np.ndarray, x0: float, y0: float, res: float,
             step: float, r_min: float,
             r_fast: float) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
    """(the polyline, corners moved out where that lets them blend; radius of each vertex's
    arc, 0 for a turn in place), as the module docstring says."""
    p = pts.copy()
    n = p.shape[0]
    out = np.zeros(n)
    used = 0.0  # tangent length the previous corner took on the segment into this one
    for i in range(1, n - 1):
        r, t = _fit(p[i - 1, 0], p[i - 1, 1], p[i, 0], p[i, 1], p[i + 1, 0], p[i + 1, 1], used,
                    _keep(p, i, r_min), blocked, x0, y0, res, step, r_min, r_fast)
        if r == 0.0 and used == 0.0:
            r, t = _moved(p, i, blocked, x0, y0, res, step, r_min, r_fast)
        out[i], used = r, t
    return p, out


@nb.njit(cache=True)
def _moved(p: np.ndarray, i: int, blocked: np.ndarray, x0: float, y0: float, res: float,
           step: float, r_min: float, r_fast: float) -> tuple[float, float]:  # pragma: no cover
    """A corner the shortcut left hugging an obstacle has no room for an arc on its inside:
    try it moved out along its bisector (OUTWARD_M), where both its new segments are
    clear; on success p[i] is moved and its (radius, tangent length) returned."""
    ux = p[i, 0] - p[i - 1, 0]
    uy = p[i, 1] - p[i - 1, 1]
    wx = p[i + 1, 0] - p[i, 0]
    wy = p[i + 1, 1] - p[i, 1]
    lu, lw = math.hypot(ux, uy), math.hypot(wx, wy)
    if lu == 0.0 or lw == 0.0:
        return 0.0, 0.0
    ox, oy = ux / lu - wx / lw, uy / lu - wy / lw  # away from the corner's inside
    lo = math.hypot(ox, oy)
    if lo < 1e-9:
        return 0.0, 0.0
    vx0, vy0 = p[i, 0], p[i, 1]
    for d in OUTWARD_M:
        vx, vy = vx0 + d * ox / lo, vy0 + d * oy / lo
        if not (segment_clear(blocked, x0, y0, res, step, p[i - 1, 0], p[i - 1, 1], vx, vy)
                and segment_clear(blocked, x0, y0, res, step, vx, vy, p[i + 1, 0], p[i + 1, 1])):
            continue
        p[i, 0], p[i, 1] = vx, vy
        r, t = _fit(p[i - 1, 0], p[i - 1, 1], vx, vy, p[i + 1, 0], p[i + 1, 1], 0.0,
                    _keep(p, i, r_min), blocked, x0, y0, res, step, r_min, r_fast)
        if r > 0.0:
            return r, t
        p[i, 0], p[i, 1] = vx0, vy0
    return 0.0, 0.0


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
    pts, rad = _corners(pts, blocked, x0, y0, res, step, r_min, r_fast)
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
