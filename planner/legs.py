"""Turn-aware leg costs between robot starts and task stations on the roadmap.

A leg is the fastest roadmap path from one endpoint (a robot's start pose or a task
station) to another, where "fastest" counts rotation in place: the search runs over a
heading-augmented graph whose states are directed roadmap edges (the node reached
and the heading the robot arrived with; on the 8-connected lattice that is the
state (node, one of 8 headings)). Leaving a state along an edge with a different
heading costs

    rotation_time(dheading) + stop_penalty,   stop_penalty = v/(2a) + v/(2d),

and every edge costs length / max_speed. The stop penalty is what a rest-to-rest
trapezoid (planner/motion.run_time) loses against cruising at v: a run of length L
takes L/v + v/(2a) + v/(2d) once it reaches cruise speed, and less when it is short
(the triangle profile lies below that tangent), so the search cost is an upper bound
of the true time of the same polyline. The search only ranks paths; every leg's
`time` is then recomputed exactly on its polyline (`polyline_time`, the duration
`planner.motion.time_path` gives).

Legs that start at a task station depend on the heading the robot stands there
with, which depends on the previous leg; the sequencing instance cannot know it. So
stations use backward searches: one cost-to-go search per target node answers "the
fastest way to j when standing at i facing h" for every station i and heading h.
The headings a robot can stand at a station with are collected to a fixpoint (the
arrival of robot legs, then of every station leg leaving with a known heading), and
the schedule's `travel[i, j]` is the slowest of those heading-specific legs. Path
expansion drives the leg for the heading the robot really has (`leg_after`), so a
schedule built on `travel` never underestimates the driven time and stays inside
its windows. The free-heading leg (`legs`, `time`, ...) gives the objective's terms.

Searches are cached in the roadmap's own `LegCache` (planner.legcache), per
(kinematics, source pose or target station), so the dispatcher's frequent replans
pay only for robot poses that moved
(measured on the paper map, 20 tasks and 3 robots: ~0.15 s cold, ~6 ms warm). The
searches and the exact leg timing are compiled with numba (as planner.seq's kernels).

`[roadmap] smoothing` post-processes the path a search chose: "shortcut" cuts it to
any-angle runs (planner.smoothing), "blend" then rounds their corners into arcs
(planner.blending). Every term of the table (time, f1, f3, f4, arrival heading) is
computed on the path so driven, so the sequencing optimises what the robot does; the
search still ranks paths by their stop-turn-go cost.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numba as nb
import numpy as np

import planner.jitable  # noqa: F401  (planner.motion's curve model, compiled into the kernels)
from planner.blending import blend, blend_polyline, radii
from planner.errors import RoadmapError
from planner.legcache import LegCache
from planner.metrics import MIN_STEP, PathMetrics, corner_terms, path_metrics
from planner.motion import (
    HEADING_EPS,
    REPEAT_ATOL,
    REPEAT_RTOL,
    SAME_POINT,
    curve_schedule,
    heading_change,
    move_shape,
    stop_penalty,
    trapezoid,
    turning_angle,
    wrap_angle,
)
from planner.problem import RoadmapLike
from planner.smoothing import NO_GRID, ShortcutGrid, shortcut, shortcut_grid, shortcut_polyline
from schemas.config import Kinematics

SNAP_EPS = SAME_POINT  # m; a start pose closer than this to its node is on the node


# planner.motion's model, compiled for the kernels below (the one formula each).
_wrap_angle = nb.njit(cache=True)(wrap_angle)
_heading_change = nb.njit(cache=True)(heading_change)
_turning_angle = nb.njit(cache=True)(turning_angle)
_trapezoid = nb.njit(cache=True)(trapezoid)


class _Lattice:
    """The roadmap as directed-edge arrays (the states of the augmented graph), and the
    inflated map its legs are shortcut on (None: legs drive the lattice path); `blend`:
    the shortcut's corners are then rounded into arcs (planner.blending)."""

    def __init__(self, roadmap: RoadmapLike) -> None:
        # Only a planner.roadmap.Roadmap built with smoothing = "shortcut" or "blend" has
        # what a shortcut needs (its grid and disc); any other RoadmapLike drives the lattice.
        grid = getattr(roadmap, "grid", None)
        mode = getattr(roadmap, "smoothing", "none")
        self.shortcut: ShortcutGrid | None = None
        if mode in ("shortcut", "blend") and grid is not None:
            self.shortcut = shortcut_grid(grid, float(getattr(roadmap, "radius", 0.0)))
        self.blend = self.shortcut is not None and mode == "blend"
        # Shortcut polylines of legs that start on a node, by their nodes: a station's
        # legs for different headings mostly share their lattice path. Blended ones too,
        # by nodes and kinematics (the radii depend on the robot).
        self.smoothed: dict[tuple[int, ...], list[tuple[float, float]]] = {}
        self.blended: dict[tuple[object, ...], tuple[np.ndarray, np.ndarray]] = {}
        g = roadmap.graph
        self.pos: dict[int, tuple[float, float]] = {}
        for n, data in g.nodes(data=True):
            p = data.get("pos")
            if p is None:
                p = roadmap.positions[n]
            self.pos[int(n)] = (float(p[0]), float(p[1]))
        self.head: list[int] = []
        self.tail: list[int] = []
        self.heading: list[float] = []
        self.length: list[float] = []
        self.out: dict[int, list[int]] = {n: [] for n in self.pos}
        self.inn: dict[int, list[int]] = {n: [] for n in self.pos}
        for u, v, data in g.edges(data=True):
            u, v = int(u), int(v)
            (xu, yu), (xv, yv) = self.pos[u], self.pos[v]
            length = data.get("length")
            if length is None:
                length = math.hypot(xv - xu, yv - yu)
            for a, b, xa, ya, xb, yb in ((u, v, xu, yu, xv, yv), (v, u, xv, yv, xu, yu)):
                e = len(self.head)
                self.tail.append(a)
                self.head.append(b)
                self.heading.append(math.atan2(yb - ya, xb - xa))
                self.length.append(float(length))
                self.out[a].append(e)
                self.inn[b].append(e)
        # The same as arrays, for compiled path extraction (`_pose_row`).
        n_nodes = max(self.pos) + 1 if self.pos else 0
        self.xy = np.zeros((n_nodes, 2))
        for n, (x, y) in self.pos.items():
            self.xy[n] = (x, y)
        self.tail_a = np.asarray(self.tail, dtype=np.int64)
        counts = np.zeros(n_nodes + 1, dtype=np.int64)
        for n, es in self.inn.items():
            counts[n + 1] = len(es)
        self.inn_ptr = np.cumsum(counts)
        self.inn_idx = np.asarray([e for n in range(n_nodes) for e in self.inn.get(n, [])],
                                  dtype=np.int64)


Csr = tuple[np.ndarray, np.ndarray, np.ndarray]  # indptr, indices, costs


def _graph_arrays(lat: _Lattice, kin: Kinematics) -> tuple[Csr, Csr]:
    """The augmented graph and its reverse as CSR arrays.

    From state e (at head(e), facing heading(e)) to every edge f leaving head(e):
    cost = length(f) / v, plus rotation_time + stop_penalty when the heading changes.
    """
    tail = np.asarray(lat.tail, dtype=np.int64)
    head = np.asarray(lat.head, dtype=np.int64)
    ang = np.asarray(lat.heading, dtype=np.float64)
    length = np.asarray(lat.length, dtype=np.float64)
    n_nodes = max(lat.pos) + 1 if lat.pos else 0
    order = np.argsort(tail, kind="stable")
    count = np.bincount(tail, minlength=n_nodes)
    first = np.concatenate([[0], np.cumsum(count)[:-1]]).astype(np.int64)
    per = count[head]  # transitions out of each state
    e_rep = np.repeat(np.arange(len(head), dtype=np.int64), per)
    offset = np.arange(len(e_rep), dtype=np.int64) - np.repeat(np.cumsum(per) - per, per)
    f = order[first[head[e_rep]] + offset]
    dh = np.abs(ang[f] - ang[e_rep])  # motion.heading_change, vectorised
    dh = np.where(dh > math.pi, 2 * math.pi - dh, dh)
    cost = length[f] / kin.max_speed + np.where(
        dh > HEADING_EPS, dh / kin.rotation_rate + stop_penalty(kin), 0.0)
    fwd = (np.concatenate([[0], np.cumsum(per)]).astype(np.int64), f, cost)
    rev_order = np.argsort(f, kind="stable")
    rcount = np.bincount(f, minlength=len(head))
    rev = (np.concatenate([[0], np.cumsum(rcount)]).astype(np.int64), e_rep[rev_order],
           cost[rev_order])
    return fwd, rev


@nb.njit(cache=True)
def _dijkstra(indptr: np.ndarray, indices: np.ndarray, costs: np.ndarray, seeds: np.ndarray,
              seed_costs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
    """Full Dijkstra over a CSR graph from several seeded states: (dist, pred)."""
    n = indptr.shape[0] - 1
    dist = np.full(n, np.inf)
    pred = np.full(n, -1, dtype=np.int64)
    done = np.zeros(n, dtype=np.bool_)
    heap = [(0.0, np.int64(0))]
    heap.pop()
    for k in range(seeds.shape[0]):
        s, c = seeds[k], seed_costs[k]
        if c < dist[s]:
            dist[s] = c
            heapq.heappush(heap, (c, s))
    while len(heap) > 0:
        d, e = heapq.heappop(heap)
        if done[e]:
            continue
        done[e] = True
        for k in range(indptr[e], indptr[e + 1]):
            f = indices[k]
            nd = d + costs[k]
            if nd < dist[f]:
                dist[f] = nd
                pred[f] = e
                heapq.heappush(heap, (nd, f))
    return dist, pred


class _Search:
    """Dijkstra over directed-edge states from one source (compiled, whole roadmap)."""

    def __init__(self, lat: _Lattice, kin: Kinematics, source: int,
                 start_heading: float | None, connector: float, graph: Csr) -> None:
        self.lat = lat
        self.source = source
        moved = start_heading is not None and connector > SNAP_EPS
        seeds = np.asarray(lat.out[source], dtype=np.int64)
        seed_costs = np.empty(len(seeds))
        for k, f in enumerate(lat.out[source]):
            c = lat.length[f] / kin.max_speed
            if start_heading is not None:
                dh = heading_change(start_heading, lat.heading[f])
                if dh > HEADING_EPS:
                    # A robot already moving along its connector must stop to turn.
                    c += dh / kin.rotation_rate + (stop_penalty(kin) if moved else 0.0)
            seed_costs[k] = c
        self.dist, self.pred = _dijkstra(*graph, seeds, seed_costs)

    def node_path(self, target: int) -> list[int] | None:
        if target == self.source:
            return [target]
        inn = self.lat.inn[target]
        if not inn:
            return None
        e = min(inn, key=lambda x: self.dist[x])  # the fastest arrival, any heading
        if not math.isfinite(self.dist[e]):
            return None
        path = [target]
        while e != -1:
            path.append(self.lat.tail[e])
            e = int(self.pred[e])
        path.reverse()
        return path


class _Backward:
    """Cost-to-go to one target node over directed-edge states (compiled, whole roadmap).

    G[e] is the search cost from standing at head(e) facing heading(e) (just after
    driving e) to arriving at the target, so one search per target answers "how do I
    get there from station i when I arrived at i with heading h" for every i and h.
    """

    def __init__(self, lat: _Lattice, target: int, reverse: Csr) -> None:
        self.lat = lat
        self.target = target
        seeds = np.asarray(lat.inn[target], dtype=np.int64)
        self.G, self.succ = _dijkstra(*reverse, seeds, np.zeros(len(seeds)))

    def path_from(self, node: int, heading: float | None, kin: Kinematics) -> list[int] | None:
        """Node path from `node` (at rest, facing `heading`; None = free) to the target."""
        lat = self.lat
        if node == self.target:
            return [node]
        best, first = math.inf, -1
        for f in lat.out[node]:
            c = lat.length[f] / kin.max_speed + float(self.G[f])
            if heading is not None:
                dh = heading_change(heading, lat.heading[f])
                if dh > HEADING_EPS:
                    c += dh / kin.rotation_rate
            if c < best:
                best, first = c, f
        if first < 0 or not math.isfinite(best):
            return None
        path, e = [node, lat.head[first]], first
        while lat.head[e] != self.target:
            e = int(self.succ[e])
            path.append(lat.head[e])
        return path


_MAX_SEARCHES = 512  # per roadmap; robot poses change every replan, stations do not


def _cache_for(roadmap: RoadmapLike) -> LegCache:
    """The roadmap's own cache, its lattice built on first use."""
    cache = roadmap.leg_cache
    with cache.lock:
        if cache.lattice is None:
            cache.lattice = _Lattice(roadmap)
    return cache


def _lattice(cache: LegCache) -> _Lattice:
    assert cache.lattice is not None, "LegCache used before _cache_for built its lattice"
    return cache.lattice


def shortcut_path(roadmap: RoadmapLike, xy: np.ndarray) -> np.ndarray:
    """`xy` shortcut as the roadmap's legs are (`[roadmap] smoothing`), or `xy` itself when
    the roadmap's legs drive the lattice: for drives planned outside the leg tables."""
    sg = _lattice(_cache_for(roadmap)).shortcut
    return xy if sg is None else shortcut(sg, xy)


def smooth_path(roadmap: RoadmapLike, xy: np.ndarray,
                kin: Kinematics) -> tuple[np.ndarray, np.ndarray | None]:
    """`xy` as the roadmap's legs drive a lattice path (`[roadmap] smoothing`): (points,
    curvature of the move into each, or None for a polyline driven stop-turn-go)."""
    lat = _lattice(_cache_for(roadmap))
    if lat.shortcut is None:
        return xy, None
    cut = shortcut(lat.shortcut, xy)
    return blend(lat.shortcut, cut, kin) if lat.blend else (cut, None)


def clear_cache(roadmap: RoadmapLike) -> None:
    """Forget the roadmap's cached searches (to time a cold build; or after it was mutated)."""
    roadmap.leg_cache.clear()


@dataclass(frozen=True)
class Endpoint:
    """Where a leg starts or ends: a roadmap node, plus an off-node pose for robot starts."""

    node: int
    x: float
    y: float
    theta: float | None = None  # None: a station, departure heading free

    @property
    def is_pose(self) -> bool:
        return self.theta is not None


@dataclass(frozen=True, eq=False)
class Leg:
    """The fastest path between two endpoints and what it costs.

    The geometric terms (planner.metrics.path_metrics of the polyline) are computed
    on first use: the table builds many heading-specific legs whose time is all the
    schedule needs. A blended leg (`curvature` set) has arcs: its points are the path
    driven, and its terms are its corners' (`planner.metrics.corner_terms`).
    """

    nodes: tuple[int, ...]  # roadmap nodes, first to last
    xy: np.ndarray  # (k, 2) polyline, starting at the robot's pose for robot legs
    time: float  # s, exact (the duration motion.time_path gives) from start_theta
    start_theta: float  # heading the robot has when the leg starts
    depart_heading: float | None  # heading of the first segment (None: zero length)
    arrive_heading: float | None  # heading of the last segment (None: zero length)
    turn_threshold: float  # rad, for f3
    curvature: np.ndarray | None = None  # (k,) of the move into each point; None: a polyline

    @cached_property
    def metrics(self) -> PathMetrics:
        return path_metrics(self.xy, self.turn_threshold, curvature=self.curvature)

    @cached_property
    def _terms(self) -> tuple[float, int, float, float]:
        # Compiled: a 200-robot table has ~45,000 pose legs, and planner.metrics'
        # numpy on each took 1-2 ms of overhead (40 s a planning run).
        xy = np.ascontiguousarray(self.xy, dtype=np.float64)
        if self.curvature is not None:
            length, turns, turned, f4 = _corner_terms(xy, self.curvature, self.turn_threshold,
                                                      HEADING_EPS)
        else:
            length, turns, turned, f4 = _leg_terms(xy, self.turn_threshold, MIN_STEP)
        return float(length), int(turns), float(turned), float(f4)

    @property
    def length(self) -> float:
        """f1 of the leg, m (as `planner.metrics.path_metrics`)."""
        return self._terms[0]

    @property
    def turns(self) -> int:
        """f3 inside the leg (vertices over the threshold)."""
        return self._terms[1]

    @property
    def turned(self) -> float:
        """Total |turn| at the leg's interior vertices, rad."""
        return self._terms[2]

    @property
    def f4(self) -> float:
        """Eq. (4) inside the leg, rad."""
        return self._terms[3]


@nb.njit(cache=True)
def _dedupe(xy: np.ndarray, eps: float) -> np.ndarray:  # pragma: no cover
    """planner.metrics.dedupe at its default step: drop a point within eps of the one before."""
    keep = np.ones(xy.shape[0], dtype=np.bool_)
    for i in range(1, xy.shape[0]):
        dx, dy = xy[i, 0] - xy[i - 1, 0], xy[i, 1] - xy[i - 1, 1]
        keep[i] = math.sqrt(dx * dx + dy * dy) > eps
    return xy[keep]


@nb.njit(cache=True)
def _block_sum(a: np.ndarray, lo: int, n: int) -> float:  # pragma: no cover
    """numpy's pairwise-summation leaf (n <= 128): eight partial sums, then the rest."""
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r = a[lo:lo + 8].copy()
    i = 8
    while i < n - (n % 8):
        for k in range(8):
            r[k] += a[lo + i + k]
        i += 8
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@nb.njit(cache=True)
def _pairwise(a: np.ndarray, lo: int, n: int) -> float:  # pragma: no cover
    """numpy's pairwise summation of a[lo:lo + n], so sums match np.sum bit for bit.

    Its recursion (halves cut to multiples of 8, leaves of <= 128) unrolled with a
    stack: numba's cache does not load recursive functions safely (a segfault)."""
    todo = [(lo, n, 0)]  # (start, count, 0: to split / 1: both halves summed)
    vals: list[float] = []
    while todo:
        start, count, state = todo.pop()
        if count <= 128:
            vals.append(_block_sum(a, start, count))
        elif state == 1:
            right = vals.pop()
            left = vals.pop()
            vals.append(left + right)
        else:
            half = count // 2
            half -= half % 8
            todo.append((start, count, 1))
            todo.append((start + half, count - half, 0))
            todo.append((start, half, 0))
    return vals[0]


@nb.njit(cache=True)
def _seg_sum(pts: np.ndarray) -> float:  # pragma: no cover
    seg = np.empty(max(pts.shape[0] - 1, 0))
    for i in range(seg.shape[0]):
        dx, dy = pts[i + 1, 0] - pts[i, 0], pts[i + 1, 1] - pts[i, 1]
        seg[i] = math.sqrt(dx * dx + dy * dy)
    return _pairwise(seg, 0, seg.shape[0])


@nb.njit(cache=True)
def _leg_terms(xy: np.ndarray, threshold: float, eps: float
               ) -> tuple[float, int, float, float]:  # pragma: no cover
    """(f1 length, f3 turns, total |turn|, f4) of a polyline: planner.metrics.path_metrics'
    arithmetic step for step, so the table is the same to the last bit."""
    raw = _dedupe(xy, eps)
    pts = _dedupe(raw, eps)
    if pts.shape[0] < 2:
        return 0.0, 0, 0.0, 0.0
    length = _seg_sum(raw)
    pts = _dedupe(pts, eps)
    n = pts.shape[0]
    if n < 3:
        return length, 0, 0.0, 0.0
    h = np.empty(n - 1)
    for i in range(n - 1):
        h[i] = math.atan2(pts[i + 1, 1] - pts[i, 1], pts[i + 1, 0] - pts[i, 0])
    ang = np.empty(n - 2)
    turns = 0
    for i in range(n - 2):
        ang[i] = _turning_angle(h[i + 1] - h[i])
        if abs(ang[i]) > threshold:
            turns += 1
    turned = _pairwise(np.abs(ang), 0, n - 2)
    f4 = _pairwise(np.abs(np.diff(ang)), 0, n - 3) if n - 2 > 1 else 0.0
    return length, turns, turned, f4


def endpoint_for_pose(roadmap: RoadmapLike, x: float, y: float, theta: float) -> Endpoint:
    return Endpoint(int(roadmap.nearest_node(x, y)), float(x), float(y), float(theta))


def endpoint_for_station(roadmap: RoadmapLike, name: str) -> Endpoint:
    node = int(roadmap.stations[name])
    p = roadmap.positions[node]
    return Endpoint(node, float(p[0]), float(p[1]), None)


def _graphs(cache: LegCache, kin: Kinematics) -> tuple[Csr, Csr]:
    """The augmented graph of `kin` and its reverse, as CSR arrays (built once)."""
    if kin not in cache.forward:
        cache.forward[kin], cache.reverse[kin] = _graph_arrays(_lattice(cache), kin)
    return cache.forward[kin], cache.reverse[kin]


def _backward(cache: LegCache, kin: Kinematics, target: int) -> _Backward:
    b = cache.backward.get((kin, target))
    if b is None:
        if len(cache.backward) >= _MAX_SEARCHES:
            cache.backward.pop(next(iter(cache.backward)))
        b = cache.backward[(kin, target)] = _Backward(_lattice(cache), target,
                                                      _graphs(cache, kin)[1])
    return b


def _search(cache: LegCache, kin: Kinematics, ep: Endpoint) -> _Search:
    lat = _lattice(cache)
    if ep.node not in lat.pos:
        raise RoadmapError(f"node {ep.node}: not a node of the roadmap")
    if ep.theta is None:
        key: tuple[object, ...] = (kin, ep.node)
        h0: float | None = None
        conn = 0.0
    else:
        nx_, ny_ = lat.pos[ep.node]
        conn = math.hypot(nx_ - ep.x, ny_ - ep.y)
        h0 = math.atan2(ny_ - ep.y, nx_ - ep.x) if conn > SNAP_EPS else ep.theta
        # The initial turn to the connector is the same for every leg from this pose,
        # so searches are shared between poses with the same node and approach heading.
        key = (kin, ep.node, round(h0, 9), conn > SNAP_EPS)
    s = cache.searches.get(key)
    if s is None:
        if len(cache.searches) >= _MAX_SEARCHES:
            cache.searches.pop(next(iter(cache.searches)))
        s = _Search(lat, kin, ep.node, h0, conn, _graphs(cache, kin)[0])
        cache.searches[key] = s
    return s


@nb.njit(cache=True)
def _polyline_time(xy: np.ndarray, theta0: float, v: float, a: float, d: float,
                   rate: float, eps: float) -> float:  # pragma: no cover
    t, theta = 0.0, theta0
    run, run_h, running = 0.0, 0.0, False
    for k in range(xy.shape[0] - 1):
        dx = xy[k + 1, 0] - xy[k, 0]
        dy = xy[k + 1, 1] - xy[k, 1]
        # motion.time_path's np.allclose(p_k, p_k+1) test for a repeated point.
        if abs(dx) <= REPEAT_ATOL + REPEAT_RTOL * abs(xy[k + 1, 0]) and \
                abs(dy) <= REPEAT_ATOL + REPEAT_RTOL * abs(xy[k + 1, 1]):
            if running:
                t += _trapezoid(run, 0.0, v, a, d)[5]
                run, running = 0.0, False
            continue
        h = math.atan2(dy, dx)
        if running:
            if _heading_change(run_h, h) < eps:
                run += math.hypot(dx, dy)
                continue
            t += _trapezoid(run, 0.0, v, a, d)[5]
        t += abs(_wrap_angle(h - theta)) / rate  # motion.rotation_time
        theta = h
        run, run_h, running = math.hypot(dx, dy), h, True
    if running:
        t += _trapezoid(run, 0.0, v, a, d)[5]
    return t


_corner_terms = nb.njit(cache=True)(corner_terms)


@nb.njit(cache=True)
def _curve_time(xy: np.ndarray, kappa: np.ndarray, theta0: float, v: float, a: float, d: float,
                rate: float, lateral: float, eps: float) -> float:  # pragma: no cover
    """Duration of `planner.motion.time_path` on a path with arcs (`curve_schedule`)."""
    n = xy.shape[0]
    if n < 2:
        return 0.0
    ts, hs = np.empty(n), np.empty(n)
    curve_schedule(xy, kappa, theta0, v, a, d, rate, lateral, eps, ts, hs)
    return ts[n - 1]


def curve_time(xy: np.ndarray, kappa: np.ndarray | None, theta0: float,
               kin: Kinematics) -> float:
    """`polyline_time`, or with arcs (`kappa` not all 0) the curve model's duration: what
    `planner.motion.time_path(xy, theta0, 0, kin, curvature=kappa)` gives."""
    pts = np.ascontiguousarray(xy, dtype=np.float64).reshape(-1, 2)
    if kappa is None or not np.any(kappa != 0.0):
        return polyline_time(pts, theta0, kin)
    return float(_curve_time(pts, np.ascontiguousarray(kappa, dtype=np.float64), float(theta0),
                             kin.max_speed, kin.max_accel, kin.max_decel, kin.rotation_rate,
                             kin.max_lateral_accel, HEADING_EPS))


def polyline_time(xy: np.ndarray, theta0: float, kin: Kinematics) -> float:
    """Duration of `planner.motion.time_path(xy, theta0, 0, kin)`, without the points.

    Same rules (zero-length steps skipped, collinear segments merged into one
    rest-to-rest run, rotation in place between runs), compiled: the leg table times
    thousands of legs per cold build.
    """
    pts = np.ascontiguousarray(xy, dtype=np.float64).reshape(-1, 2)
    return float(_polyline_time(pts, float(theta0), kin.max_speed, kin.max_accel,
                                kin.max_decel, kin.rotation_rate, HEADING_EPS))


def _make_leg(lat: _Lattice, src: Endpoint, nodes: list[int], kin: Kinematics,
              threshold: float) -> Leg:
    pts = [lat.pos[n] for n in nodes]
    lead = src.is_pose and math.hypot(pts[0][0] - src.x, pts[0][1] - src.y) > SNAP_EPS
    if lead:
        pts.insert(0, (src.x, src.y))
    if lat.shortcut is not None:
        key = tuple(nodes)
        cut = None if lead else lat.smoothed.get(key)
        if cut is None:
            cut = [(float(x), float(y))
                   for x, y in shortcut(lat.shortcut, np.asarray(pts)).tolist()]
            if not lead:  # a robot's pose is seldom met twice: not kept
                if len(lat.smoothed) >= 64 * _MAX_SEARCHES:
                    lat.smoothed.pop(next(iter(lat.smoothed)))
                lat.smoothed[key] = cut
        pts = cut
    steps = [(b[0] - a[0], b[1] - a[1]) for a, b in zip(pts[:-1], pts[1:], strict=True)]
    moving = [d for d in steps if math.hypot(d[0], d[1]) > SNAP_EPS]
    dep = math.atan2(moving[0][1], moving[0][0]) if moving else None
    arr = math.atan2(moving[-1][1], moving[-1][0]) if moving else None
    if src.theta is not None:
        theta0 = src.theta
    else:
        theta0 = dep if dep is not None else 0.0
    xy = np.asarray(pts, dtype=float).reshape(-1, 2)
    if lat.blend:
        xy, kappa = _blended(lat, tuple(nodes), xy, kin, lead)
        # A corner moved out to take its arc may turn the first or last segment.
        dep, arr = _end_tangents(xy, kappa)
        if src.theta is None:
            theta0 = dep if dep is not None else 0.0
        return Leg(tuple(nodes), xy, curve_time(xy, kappa, theta0, kin), theta0, dep, arr,
                   threshold, kappa)
    return Leg(tuple(nodes), xy, polyline_time(xy, theta0, kin), theta0, dep, arr, threshold)


def _end_tangents(xy: np.ndarray, kappa: np.ndarray) -> tuple[float | None, float | None]:
    """Tangents the path leaves and arrives with (its first and last moves longer than
    SNAP_EPS; None when it does not move)."""
    moves = [k for k in range(1, len(xy))
             if math.hypot(xy[k, 0] - xy[k - 1, 0], xy[k, 1] - xy[k - 1, 1]) > SNAP_EPS]
    if not moves:
        return None, None
    a, b = moves[0], moves[-1]
    dep = move_shape(xy[a - 1, 0], xy[a - 1, 1], xy[a, 0], xy[a, 1], kappa[a])[0]
    arr = move_shape(xy[b - 1, 0], xy[b - 1, 1], xy[b, 0], xy[b, 1], kappa[b])[1]
    return float(dep), float(arr)


def _blended(lat: _Lattice, nodes: tuple[int, ...], xy: np.ndarray, kin: Kinematics,
             lead: bool) -> tuple[np.ndarray, np.ndarray]:
    """The shortcut `xy` of a leg over `nodes` blended for `kin` (kept unless it starts at a
    robot's pose, as the shortcuts are)."""
    key = (kin, nodes)
    got = None if lead else lat.blended.get(key)
    if got is None:
        assert lat.shortcut is not None
        got = blend(lat.shortcut, xy, kin)
        if not lead:
            if len(lat.blended) >= 64 * _MAX_SEARCHES:
                lat.blended.pop(next(iter(lat.blended)))
            lat.blended[key] = got
    return got


@nb.njit(cache=True)
def _pose_row(dist: np.ndarray, pred: np.ndarray, inn_ptr: np.ndarray, inn_idx: np.ndarray,
              tail: np.ndarray, xy: np.ndarray, source: int, targets: np.ndarray,
              sx: float, sy: float, theta0: float, snap: float, v: float, a: float,
              d: float, rate: float, heading_eps: float, threshold: float, min_step: float,
              smooth: bool, blocked: np.ndarray, gx0: float, gy0: float, gres: float,
              gstep: float, arcs: bool, r_min: float, r_fast: float,
              lateral: float) -> np.ndarray:  # pragma: no cover
    """Per target: (time, f1, f3, turned, f4, arrive heading or nan, reachable) of the leg
    from a robot's pose, as `_Search.node_path` + `_make_leg` would build it (`smooth`:
    shortcut on `blocked`, planner.smoothing; `arcs`: then blended, planner.blending)."""
    out = np.full((targets.shape[0], 7), np.nan)
    nodes = np.empty(tail.shape[0] + 1, dtype=np.int64)
    for k in range(targets.shape[0]):
        t = targets[k]
        out[k, 6] = 0.0
        count = 0
        if t == source:
            nodes[0] = t
            count = 1
        else:
            e, best = -1, np.inf
            for q in range(inn_ptr[t], inn_ptr[t + 1]):
                if dist[inn_idx[q]] < best:  # the first of the fastest arrivals
                    e, best = inn_idx[q], dist[inn_idx[q]]
            if e < 0 or not np.isfinite(best):
                continue
            nodes[0] = t
            count = 1
            while e != -1:
                nodes[count] = tail[e]
                count += 1
                e = pred[e]
        lead = 1 if math.hypot(xy[nodes[count - 1], 0] - sx,
                               xy[nodes[count - 1], 1] - sy) > snap else 0
        pts = np.empty((count + lead, 2))
        if lead:
            pts[0, 0], pts[0, 1] = sx, sy
        for i in range(count):
            n = nodes[count - 1 - i]
            pts[lead + i, 0], pts[lead + i, 1] = xy[n, 0], xy[n, 1]
        if smooth:
            pts = shortcut_polyline(pts, blocked, gx0, gy0, gres, gstep)
        for i in range(pts.shape[0] - 2, -1, -1):
            dx, dy = pts[i + 1, 0] - pts[i, 0], pts[i + 1, 1] - pts[i, 1]
            if math.hypot(dx, dy) > snap:
                out[k, 5] = math.atan2(dy, dx)
                break
        if arcs:
            pts, kap = blend_polyline(pts, blocked, gx0, gy0, gres, gstep, r_min, r_fast)
            for i in range(pts.shape[0] - 1, 0, -1):  # `_end_tangents`' arrival
                if math.hypot(pts[i, 0] - pts[i - 1, 0], pts[i, 1] - pts[i - 1, 1]) > snap:
                    out[k, 5] = move_shape(pts[i - 1, 0], pts[i - 1, 1], pts[i, 0], pts[i, 1],
                                           kap[i])[1]
                    break
            curved = False
            for q in range(kap.shape[0]):
                curved = curved or kap[q] != 0.0
            if curved:
                out[k, 0] = _curve_time(pts, kap, theta0, v, a, d, rate, lateral, heading_eps)
            else:
                out[k, 0] = _polyline_time(pts, theta0, v, a, d, rate, heading_eps)
            out[k, 1], out[k, 2], out[k, 3], out[k, 4] = corner_terms(pts, kap, threshold,
                                                                      heading_eps)
        else:
            out[k, 0] = _polyline_time(pts, theta0, v, a, d, rate, heading_eps)
            out[k, 1], out[k, 2], out[k, 3], out[k, 4] = _leg_terms(pts, threshold, min_step)
        out[k, 6] = 1.0
    return out


def _pose_rows(cache: LegCache, kin: Kinematics, sources: Sequence[Endpoint],
               targets: Sequence[Endpoint], threshold: float) -> np.ndarray:
    """(len(sources), len(targets), 7) of `_pose_row`: the table's terms of every leg from a
    robot's pose, without building its `Leg` (seen: 62,000 legs built in Python, 24 s of
    a 200-robot planning run; a route uses one per robot, built on demand)."""
    lat = _lattice(cache)
    tnodes = np.asarray([t.node for t in targets], dtype=np.int64)
    sg = lat.shortcut
    blocked, gx0, gy0, gres, gstep = (sg.blocked, sg.x0, sg.y0, sg.resolution, sg.step) \
        if sg is not None else (NO_GRID, 0.0, 0.0, 1.0, 1.0)
    r_min, r_fast = radii(kin)
    out = np.empty((len(sources), len(targets), 7))
    for i, src in enumerate(sources):
        srch = _search(cache, kin, src)
        assert src.theta is not None
        out[i] = _pose_row(srch.dist, srch.pred, lat.inn_ptr, lat.inn_idx, lat.tail_a, lat.xy,
                           src.node, tnodes, src.x, src.y, src.theta, SNAP_EPS, kin.max_speed,
                           kin.max_accel, kin.max_decel, kin.rotation_rate, HEADING_EPS,
                           threshold, MIN_STEP, sg is not None, blocked, gx0, gy0, gres, gstep,
                           lat.blend, r_min, r_fast, kin.max_lateral_accel)
    return out


def compute_legs(roadmap: RoadmapLike, sources: Sequence[Endpoint],
                 targets: Sequence[Endpoint], kin: Kinematics,
                 turn_threshold: float) -> list[list[Leg | None]]:
    """legs[i][j]: the fastest leg from sources[i] to targets[j] (None: unreachable)."""
    cache = _cache_for(roadmap)
    lat = _lattice(cache)
    for t in targets:
        if t.node not in lat.pos:
            raise RoadmapError(f"node {t.node}: not a node of the roadmap")
    out: list[list[Leg | None]] = []
    with cache.lock:
        for src in sources:
            s = _search(cache, kin, src)
            row: list[Leg | None] = []
            for t in targets:
                key = (kin, src, t.node, turn_threshold)
                if key not in cache.legs:
                    if len(cache.legs) >= 64 * _MAX_SEARCHES:
                        cache.legs.pop(next(iter(cache.legs)))
                    p = s.node_path(t.node)
                    cache.legs[key] = (
                        None if p is None else _make_leg(lat, src, p, kin, turn_threshold))
                row.append(cache.legs[key])
            out.append(row)
    return out


_MISSING = object()


def _hkey(h: float) -> int:
    return round(h * 1e6)


def _station_leg(cache: LegCache, kin: Kinematics, src: Endpoint, heading: float | None,
                 target: int, threshold: float) -> Leg | None:
    """Fastest leg from station `src` standing with `heading` (None: free) to `target`."""
    key = ("after", kin, src.node, None if heading is None else _hkey(heading), target,
           threshold)
    # One look-up on a hit: the key's hash (a pydantic model's among it) is most of the
    # cost of a leg table built from a warm cache (about 10,000 look-ups a table).
    leg = cache.legs.get(key, _MISSING)
    if leg is not _MISSING:
        return leg  # type: ignore[return-value]
    if len(cache.legs) >= 64 * _MAX_SEARCHES:
        cache.legs.pop(next(iter(cache.legs)))
    path = _backward(cache, kin, target).path_from(src.node, heading, kin)
    start = Endpoint(src.node, src.x, src.y, heading)
    made = None if path is None else _make_leg(_lattice(cache), start, path, kin, threshold)
    cache.legs[key] = made
    return made


@dataclass(frozen=True)
class LegTable:
    """Legs between every pair of endpoints (robot starts first, then tasks).

    Arrays are (n, n) with n = len(endpoints); unreachable legs have inf time and
    length. Rows of robot starts are only meaningful towards tasks (nothing drives
    back to a start); their `Leg`s are not kept (`legs` holds None there) but built by
    `leg(i, j)` on demand. `legs`/`time`/`length`/... describe the leg from a station with
    a free heading (the objective's arc terms); `travel` is the schedule's bound: the
    slowest, over every heading a robot can stand at station i with, of the fastest
    leg from i to j given that heading (`leg_after`). Endpoints that are equal (tasks at
    one station) share their legs: `legs` and `after` are indexed by distinct endpoint
    (`index[i]` for endpoint i), and `leg(i, j)` reads them by endpoint.
    """

    endpoints: tuple[Endpoint, ...]
    legs: tuple[tuple[Leg | None, ...], ...]
    length: np.ndarray
    time: np.ndarray
    turns: np.ndarray
    turned: np.ndarray
    f4: np.ndarray
    travel: np.ndarray  # s; never less than the driven time of leg_after(i, j, h)
    after: dict[tuple[int, int, int], Leg]  # (i, j, heading key) -> leg
    roadmap: RoadmapLike
    kinematics: Kinematics
    turn_threshold: float
    index: tuple[int, ...] | None = None
    """Distinct endpoint of each endpoint (None: all distinct, in order)."""

    def _u(self, i: int) -> int:
        return i if self.index is None else self.index[i]

    def leg(self, i: int, j: int) -> Leg | None:
        """The free-heading leg from endpoint i to endpoint j (from a robot's pose: its leg,
        built now: the table holds only its terms)."""
        src = self.endpoints[i]
        if src.is_pose:
            if not np.isfinite(self.time[i, j]):
                return None
            return compute_legs(self.roadmap, [src], [self.endpoints[j]], self.kinematics,
                                self.turn_threshold)[0][0]
        return self.legs[self._u(i)][self._u(j)]

    @property
    def reachable(self) -> np.ndarray:
        return np.isfinite(self.time)

    @property
    def depart_bound(self) -> np.ndarray:
        """What the schedule adds to the free-heading leg time for the turn at a station."""
        return self.travel - self.time

    def leg_after(self, i: int, j: int, heading: float) -> Leg | None:
        """The leg from endpoint i to j for a robot standing at i facing `heading`."""
        src = self.endpoints[i]
        if src.is_pose:
            return self.leg(i, j)
        leg = self.after.get((self._u(i), self._u(j), _hkey(heading)))
        if leg is not None:
            return leg
        # A heading the table did not foresee (cannot happen on roadmap legs; kept so a
        # caller with an odd pose still gets the fastest leg).
        cache = _cache_for(self.roadmap)
        with cache.lock:
            return _station_leg(cache, self.kinematics, src, heading, self.endpoints[j].node,
                                self.turn_threshold)


def build_leg_table(roadmap: RoadmapLike, endpoints: Sequence[Endpoint], kin: Kinematics,
                    turn_threshold: float) -> LegTable:
    """All legs between `endpoints` for one robot kinematics.

    Built over the distinct endpoints, then spread to all: a planning run's tasks
    crowd a few stations (seen: 201 tasks at 16 stations took 4 s of Python look-ups
    for 40,000 pairs, against 0.1 s for the searches)."""
    eps = tuple(endpoints)
    first: dict[Endpoint, int] = {}
    index = tuple(first.setdefault(e, len(first)) for e in eps)
    if len(first) == len(eps):
        return _distinct_table(roadmap, eps, kin, turn_threshold)
    tab = _distinct_table(roadmap, tuple(first), kin, turn_threshold)
    ix = np.asarray(index)
    sub = np.ix_(ix, ix)
    return dataclasses.replace(
        tab, endpoints=eps, length=tab.length[sub], time=tab.time[sub],
        turns=tab.turns[sub], turned=tab.turned[sub], f4=tab.f4[sub], travel=tab.travel[sub],
        index=index)


def _distinct_table(roadmap: RoadmapLike, endpoints: Sequence[Endpoint], kin: Kinematics,
                    turn_threshold: float) -> LegTable:
    """`build_leg_table` over distinct endpoints.

    Robot poses search forwards (one search per pose); stations use one backward
    cost-to-go search per target node, which gives the leg from every station for
    every heading the robot may stand there with (the arrival headings of the legs
    that can end there).
    """
    eps = tuple(endpoints)
    n = len(eps)
    cache = _cache_for(roadmap)
    for t in eps:
        if t.node not in _lattice(cache).pos:
            raise RoadmapError(f"node {t.node}: not a node of the roadmap")
    poses = [i for i in range(n) if eps[i].is_pose]
    with cache.lock:
        rows = _pose_rows(cache, kin, [eps[i] for i in poses], eps, turn_threshold)
    legs: list[list[Leg | None]] = [[None] * n for _ in range(n)]  # pose rows: on demand
    stations = [i for i in range(n) if not eps[i].is_pose]
    # Headings a robot can stand at each station node with: the arrival of a robot's
    # first leg, then, to a fixpoint, the arrival of every leg leaving a station with
    # a heading already known there (one backward search per target answers all of
    # them, so the fixpoint costs path extractions, not searches).
    heads: dict[int, dict[int, float]] = {eps[i].node: {} for i in stations}
    work: list[tuple[int, float]] = []

    def arrive(node: int, h: float) -> None:
        if node in heads and _hkey(h) not in heads[node]:
            heads[node][_hkey(h)] = h
            work.append((node, h))

    for r, i in enumerate(poses):
        for j in stations:
            if rows[r, j, 6]:
                h = rows[r, j, 5]
                arrive(eps[j].node, float(eps[i].theta or 0.0) if math.isnan(h) else float(h))
    rep = {eps[i].node: i for i in stations}  # one endpoint per station node
    with cache.lock:
        while work:
            node, h = work.pop()
            src = eps[rep[node]]
            for j in stations:
                leg = _station_leg(cache, kin, src, h, eps[j].node, turn_threshold)
                if leg is not None and leg.arrive_heading is not None:
                    arrive(eps[j].node, leg.arrive_heading)
        travel = np.full((n, n), np.inf)
        after: dict[tuple[int, int, int], Leg] = {}
        for r, i in enumerate(poses):
            travel[i] = np.where(rows[r, :, 6] > 0, rows[r, :, 0], np.inf)
        for i in stations:
            for j in range(n):
                target = eps[j].node
                free = _station_leg(cache, kin, eps[i], None, target, turn_threshold)
                legs[i][j] = free
                if free is None:
                    continue
                worst = free.time
                for hk, h in heads[eps[i].node].items():
                    leg = _station_leg(cache, kin, eps[i], h, target, turn_threshold)
                    if leg is not None:
                        after[(i, j, hk)] = leg
                        worst = max(worst, leg.time)
                travel[i, j] = worst
    length = np.full((n, n), np.inf)
    time = np.full((n, n), np.inf)
    turns = np.zeros((n, n))
    turned = np.zeros((n, n))
    f4 = np.zeros((n, n))
    for r, i in enumerate(poses):
        ok = rows[r, :, 6] > 0
        time[i] = travel[i]
        length[i] = np.where(ok, rows[r, :, 1], np.inf)
        turns[i], turned[i], f4[i] = (np.where(ok, rows[r, :, c], 0.0) for c in (2, 3, 4))
    for i in range(n):
        for j in range(n):
            leg = legs[i][j]
            if leg is not None:
                length[i, j] = leg.length
                time[i, j] = leg.time
                turns[i, j] = leg.turns
                turned[i, j] = leg.turned
                f4[i, j] = leg.f4
    return LegTable(eps, tuple(tuple(r) for r in legs), length, time, turns, turned, f4,
                    travel, after, roadmap, kin, turn_threshold)


__all__ = [
    "Endpoint", "Leg", "LegTable", "build_leg_table", "clear_cache", "compute_legs",
    "curve_time", "endpoint_for_pose", "endpoint_for_station", "polyline_time", "shortcut_path",
    "smooth_path", "stop_penalty",
]
