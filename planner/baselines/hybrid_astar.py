"""Hybrid A* (Dolgov, Thrun, Montemerlo, Diebel 2008) on the occupancy grid.

States are continuous poses (x, y, theta); the closed set is keyed by a cell of
`key_res` metres and one of `theta_bins` heading bins, so each discrete cell keeps
the first continuous pose that reached it. Successors are forward arcs of length
`step` with curvatures in {-k, -k/2, 0, k/2, k}, k = 1/min_turn_radius (a car-like
robot: no turning in place, no reverse, so the analytic expansion is a Dubins shot,
not Reeds-Shepp). Heuristic: max(Euclidean distance, holonomic distance with
obstacles from a Dijkstra on a coarse grid), the two heuristics of the paper. Every
`shot_every` expansions the search tries Dubins curves to the goal (which has no
prescribed heading: `goal_headings` candidates, shortest first) and stops at the
first collision-free one whose final heading leaves a free forward arc (without
reverse, arriving nose-first at a shelf would strand the robot for the next leg).

Collision checks use the robot's rectangular footprint: points every `check_step`
metres on its outline, at poses every `check_step` metres along the path, looked up
in the grid inflated by half a cell diagonal plus a sampling margin, so the swept
footprint is clear of every occupied cell.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from planner.baselines.dubins import DubinsPath, dubins_paths
from planner.baselines.gridutil import dilate
from planner.baselines.result import NoPathError, PathResult, StartBlockedError, polyline_length
from planner.motion import curve_speed, turning_angle
from schemas.config import Footprint, Kinematics

TWO_PI = 2.0 * math.pi
SHOT_CANDIDATES = 8  # shortest Dubins words tried per analytic expansion
DEPART_M = 1.0  # a goal pose must leave this much forward arc free (no reverse gear)


@dataclass(frozen=True)
class HybridAStarParams:
    min_turn_radius: float = 0.5  # m; narrow enough for a U-turn in a 2.5 m aisle
    step: float = 0.3  # m, arc length of one motion primitive (> key cell diagonal)
    key_res: float = 0.2  # m
    theta_bins: int = 72
    steer_cost: float = 0.05  # extra cost per metre per unit of |curvature * radius|
    steer_change_cost: float = 0.1  # extra cost per unit change of curvature * radius
    shot_every: int = 5
    goal_headings: int = 16
    check_step: float = 0.05  # m
    heuristic_res: float = 0.2  # m, cell of the holonomic-heuristic Dijkstra
    max_expansions: int = 60_000

    def __post_init__(self) -> None:
        for name in ("min_turn_radius", "step", "key_res", "check_step", "heuristic_res"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number of metres (got {v})")
        if self.step <= self.key_res * math.sqrt(2):
            raise ValueError(f"step ({self.step}) must exceed the key cell diagonal "
                             f"({self.key_res * math.sqrt(2):.3f}) or the search cannot move")
        if self.theta_bins < 8 or self.shot_every < 1 or self.goal_headings < 1:
            raise ValueError("theta_bins >= 8, shot_every >= 1 and goal_headings >= 1 required")


class FootprintChecker:
    """Is the rectangle (or circle) footprint at a batch of poses clear of the grid?"""

    def __init__(self, grid: object, footprint: Footprint, check_step: float) -> None:
        occ = np.asarray(grid.occupied).astype(bool)  # type: ignore[attr-defined]
        self.res = float(grid.resolution)  # type: ignore[attr-defined]
        o = grid.origin  # type: ignore[attr-defined]
        self.x0, self.y0 = float(o[0]), float(o[1])
        # A query point lies within half a cell diagonal of its cell centre; the outline
        # points and the path samples are check_step apart, and between two samples an
        # outline point moves at most check_step * (1 + bounding radius * curvature <= 2).
        margin = self.res * math.sqrt(2) / 2 + check_step * 1.5
        self.blocked = dilate(occ, margin / self.res)
        self.rows, self.cols = occ.shape
        self.local = _outline(footprint, check_step)

    def poses_free(self, poses: np.ndarray) -> bool:
        """poses (S, 3) -> True when every outline point of every pose is in a free cell."""
        c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
        lx, ly = self.local[:, 0][None, :], self.local[:, 1][None, :]
        xs = poses[:, 0:1] + c * lx - s * ly
        ys = poses[:, 1:2] + s * lx + c * ly
        cc = np.floor((xs - self.x0) / self.res).astype(np.int64)
        rr = np.floor((ys - self.y0) / self.res).astype(np.int64)
        if cc.min() < 0 or rr.min() < 0 or cc.max() >= self.cols or rr.max() >= self.rows:
            return False
        return not bool(self.blocked[rr, cc].any())


def _outline(fp: Footprint, step: float) -> np.ndarray:
    """Points on the footprint's outline and centre line, at most `step` apart."""
    if fp.shape == "circle":
        k = max(8, int(math.ceil(TWO_PI * fp.radius / step)))
        a = np.linspace(0, TWO_PI, k, endpoint=False)
        ring = np.stack([fp.radius * np.cos(a), fp.radius * np.sin(a)], axis=1)
        return np.vstack([ring, [[0.0, 0.0]]])
    hl, hw = fp.length / 2, fp.width / 2
    corners = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw], [hl, hw]])
    pts = []
    for a, b in zip(corners[:-1], corners[1:], strict=True):
        k = max(1, int(math.ceil(np.linalg.norm(b - a) / step)))
        t = np.linspace(0, 1, k, endpoint=False)[:, None]
        pts.append(a + t * (b - a))
    k = max(1, int(math.ceil(2 * hl / step)))
    pts.append(np.stack([np.linspace(-hl, hl, k + 1), np.zeros(k + 1)], axis=1))
    return np.vstack(pts)


def _arc(x: float, y: float, th: float, kappa: float, s: np.ndarray) -> np.ndarray:
    """Poses (len(s), 3) after arc length s along curvature kappa from (x, y, th)."""
    if abs(kappa) < 1e-9:
        return np.stack([x + s * math.cos(th), y + s * math.sin(th), np.full_like(s, th)], axis=1)
    nth = th + kappa * s
    return np.stack([x + (np.sin(nth) - math.sin(th)) / kappa,
                     y - (np.cos(nth) - math.cos(th)) / kappa, nth], axis=1)


def holonomic_heuristic(blocked: np.ndarray, res: float, x0: float, y0: float,
                        goal: tuple[float, float], cell: float) -> tuple[np.ndarray, float]:
    """Dijkstra distance (m) to `goal` on a grid of `cell` metres; a coarse cell is blocked
    when most of its fine cells are (so narrow gaps do not vanish)."""
    f = max(1, int(round(cell / res)))
    rows, cols = blocked.shape[0] // f, blocked.shape[1] // f
    coarse = blocked[: rows * f, : cols * f].reshape(rows, f, cols, f).mean(axis=(1, 3)) > 0.5
    step = f * res
    gr = min(max(int((goal[1] - y0) / step), 0), rows - 1)
    gc = min(max(int((goal[0] - x0) / step), 0), cols - 1)
    dist = np.full((rows, cols), np.inf)
    dist[gr, gc] = 0.0
    heap = [(0.0, gr, gc)]
    moves = [(dr, dc, step * math.hypot(dr, dc)) for dr in (-1, 0, 1) for dc in (-1, 0, 1)
             if dr or dc]
    while heap:
        d, r, c = heapq.heappop(heap)
        if d > dist[r, c]:
            continue
        for dr, dc, w in moves:
            nr, nc = r + dr, c + dc
            if 0 <= nr < rows and 0 <= nc < cols and not coarse[nr, nc] and d + w < dist[nr, nc]:
                dist[nr, nc] = d + w
                heapq.heappush(heap, (d + w, nr, nc))
    return dist, step


def hybrid_astar(
    grid: object,
    footprint: Footprint,
    start: tuple[float, float, float],
    goal: tuple[float, float],
    params: HybridAStarParams | None = None,
    checker: FootprintChecker | None = None,
) -> PathResult:
    """A forward, curvature-bounded path from pose `start` to point `goal` (any final heading).

    Returns poses sampled every `check_step` metres (`theta` filled in). Raises
    StartBlockedError when the start or goal footprint collides, NoPathError when the
    search exhausts its states or `max_expansions`.
    """
    p = params or HybridAStarParams()
    chk = checker or FootprintChecker(grid, footprint, p.check_step)
    sx, sy, sth = (float(v) for v in start)
    gx, gy = float(goal[0]), float(goal[1])
    if not chk.poses_free(np.array([[sx, sy, sth]])):
        raise StartBlockedError(f"Hybrid A*: start pose ({sx:.2f}, {sy:.2f}, {sth:.2f}) collides")
    if not any(chk.poses_free(np.array([[gx, gy, a]]))
               for a in np.linspace(-math.pi, math.pi, p.goal_headings, endpoint=False)):
        raise StartBlockedError(f"Hybrid A*: goal ({gx:.2f}, {gy:.2f}) collides at every heading")
    if math.hypot(gx - sx, gy - sy) < 1e-6:
        pose = np.array([[sx, sy, sth]])
        return PathResult(pose[:, :2].copy(), 0.0, 0, pose[:, 2].copy())
    hmap, hcell = holonomic_heuristic(chk.blocked, chk.res, chk.x0, chk.y0, (gx, gy),
                                      p.heuristic_res)
    hrows, hcols = hmap.shape

    def h(x: float, y: float) -> float:
        r = min(max(int((y - chk.y0) / hcell), 0), hrows - 1)
        c = min(max(int((x - chk.x0) / hcell), 0), hcols - 1)
        hv = hmap[r, c]
        e = math.hypot(gx - x, gy - y)
        return e if not math.isfinite(hv) else max(e, hv - hcell)

    kmax = 1.0 / p.min_turn_radius
    kappas = (-kmax, -kmax / 2, 0.0, kmax / 2, kmax)
    n_chk = max(2, int(math.ceil(p.step / p.check_step)) + 1)
    s_samples = np.linspace(0.0, p.step, n_chk)
    bin_w = TWO_PI / p.theta_bins

    def key(x: float, y: float, th: float) -> tuple[int, int, int]:
        return (int(math.floor(x / p.key_res)), int(math.floor(y / p.key_res)),
                int(math.floor((th % TWO_PI) / bin_w)) % p.theta_bins)

    # Node arrays: pose, parent, curvature used to reach it, and its arc samples.
    poses: list[tuple[float, float, float]] = [(sx, sy, sth)]
    parent: list[int] = [-1]
    kappa_in: list[float] = [0.0]
    segs: list[np.ndarray] = [np.array([[sx, sy, sth]])]
    gcost: list[float] = [0.0]
    best_g: dict[tuple[int, int, int], float] = {key(sx, sy, sth): 0.0}
    closed: set[tuple[int, int, int]] = set()
    heap: list[tuple[float, int]] = [(h(sx, sy), 0)]
    goal_ths = np.linspace(-math.pi, math.pi, p.goal_headings, endpoint=False)
    expansions = 0
    while heap:
        _, i = heapq.heappop(heap)
        x, y, th = poses[i]
        k = key(x, y, th)
        if k in closed:
            continue
        closed.add(k)
        expansions += 1
        if expansions > p.max_expansions:
            raise NoPathError(f"Hybrid A*: {p.max_expansions} expansions without reaching "
                              f"({gx:.2f}, {gy:.2f}) from ({sx:.2f}, {sy:.2f})")
        if expansions % p.shot_every == 1:
            shot = _analytic(chk, (x, y, th), (gx, gy), goal_ths, p)
            if shot is not None:
                return _assemble(i, shot, parent, segs, p.check_step, expansions)
        for kap in kappas:
            arc = _arc(x, y, th, kap, s_samples)
            nx_, ny_, nth = (float(v) for v in arc[-1])
            nk = key(nx_, ny_, nth)
            if nk in closed:
                continue
            cost = gcost[i] + p.step * (1 + p.steer_cost * abs(kap) * p.min_turn_radius) \
                + p.steer_change_cost * abs(kap - kappa_in[i]) * p.min_turn_radius
            if cost >= best_g.get(nk, math.inf):
                continue
            if not chk.poses_free(arc[1:]):
                continue
            best_g[nk] = cost
            poses.append((nx_, ny_, nth))
            parent.append(i)
            kappa_in.append(kap)
            segs.append(arc[1:])
            gcost.append(cost)
            heapq.heappush(heap, (cost + h(nx_, ny_), len(poses) - 1))
    raise NoPathError(f"Hybrid A*: no forward path with turning radius {p.min_turn_radius} m "
                      f"from ({sx:.2f}, {sy:.2f}) to ({gx:.2f}, {gy:.2f}) (search space exhausted)")


def _analytic(chk: FootprintChecker, pose: tuple[float, float, float], goal: tuple[float, float],
              goal_ths: np.ndarray, p: HybridAStarParams) -> DubinsPath | None:
    cands: list[DubinsPath] = []
    for gth in goal_ths:
        cands.extend(dubins_paths(pose, (goal[0], goal[1], float(gth)), p.min_turn_radius))
    cands.sort(key=lambda d: d.length)
    for d in cands[:SHOT_CANDIDATES]:
        # A coarse pass first: most shots through a shelf fail within a few samples.
        if chk.poses_free(d.sample(0.25)) and chk.poses_free(d.sample(p.check_step)) \
                and _departable(chk, d.pose_at(d.length), p):
            return d
    return None


def _departable(chk: FootprintChecker, pose: tuple[float, float, float],
                p: HybridAStarParams) -> bool:
    """Can a forward-only robot leave `pose` (one free arc of DEPART_M)? Without reverse,
    a goal heading that faces a shelf is a dead end for the next leg."""
    s = np.linspace(0.0, DEPART_M, int(math.ceil(DEPART_M / p.check_step)) + 1)
    k = 1.0 / p.min_turn_radius
    return any(chk.poses_free(_arc(pose[0], pose[1], pose[2], kap, s)) for kap in (0.0, k, -k))


def _assemble(i: int, shot: DubinsPath, parent: list[int], segs: list[np.ndarray],
              step: float, expansions: int) -> PathResult:
    chain = []
    while i != -1:
        chain.append(segs[i])
        i = parent[i]
    chain.reverse()
    tail = shot.sample(step)[1:]
    poses = np.vstack([*chain, tail]) if len(tail) else np.vstack(chain)
    xy = poses[:, :2].copy()
    return PathResult(xy, polyline_length(xy), expansions,
                      np.arctan2(np.sin(poses[:, 2]), np.cos(poses[:, 2])))


def move_curvature(xy: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Curvature of the move into each sample of a Hybrid A* path (its primitives are
    arcs: the heading change over the step), as plans carry it (`Waypoint.curvature`)."""
    pts = np.asarray(xy, dtype=float)
    out = np.zeros(len(pts))
    if len(pts) < 2:
        return out
    ds = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    dth = turning_angle(np.diff(np.asarray(theta, dtype=float)))
    out[1:] = np.where(ds > 1e-9, dth / np.maximum(ds, 1e-9), 0.0)
    return out


def drive_time(xy: np.ndarray, theta: np.ndarray, kin: Kinematics,
               lateral: bool = False) -> float:
    """Seconds to drive a Hybrid A* path from rest to rest without stopping to turn.

    A differential-drive robot follows an arc of curvature k at speed v only while
    its yaw rate v*|k| stays within `rotation_rate`, so the speed at each sample is
    capped at min(max_speed, rotation_rate / |k|); the usual forward (acceleration)
    and backward (deceleration) passes then give the fastest feasible profile.
    `lateral`: the cap is also the lateral-acceleration one, planner.motion.curve_speed,
    as blended roadmap legs are driven (issue 20: the comparison on equal terms).
    """
    pts = np.asarray(xy, dtype=float)
    if len(pts) < 2:
        return 0.0
    ds = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    dth = np.abs(turning_angle(np.diff(np.asarray(theta, dtype=float))))
    kappa = np.where(ds > 1e-9, dth / np.maximum(ds, 1e-9), 0.0)
    if lateral:
        cap_seg = np.asarray([curve_speed(float(k), kin.max_speed, kin.rotation_rate,
                                          kin.max_lateral_accel) for k in kappa])
    else:
        cap_seg = np.minimum(kin.max_speed, kin.rotation_rate / np.maximum(kappa, 1e-9))
    n = len(pts)
    cap = np.full(n, kin.max_speed)
    cap[:-1] = np.minimum(cap[:-1], cap_seg)
    cap[1:] = np.minimum(cap[1:], cap_seg)
    cap[0] = cap[-1] = 0.0
    v = cap.copy()
    for i in range(1, n):
        v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2 * kin.max_accel * ds[i - 1]))
    for i in range(n - 2, -1, -1):
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2 * kin.max_decel * ds[i]))
    mean_v = 0.5 * (v[:-1] + v[1:])
    moving = ds > 1e-12
    # A segment that starts and ends at rest has mean speed 0; use the time of a
    # triangle profile over it instead (only the very first/last sample, or a zero cap).
    t = np.where(mean_v > 1e-9, ds / np.maximum(mean_v, 1e-9),
                 2.0 * np.sqrt(ds / max(kin.max_accel, 1e-9)))
    return float(t[moving].sum())


__all__ = [
    "FootprintChecker", "HybridAStarParams", "drive_time", "holonomic_heuristic", "hybrid_astar",
    "move_curvature",
]
