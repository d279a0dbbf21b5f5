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
`time` is then recomputed exactly with `planner.motion.time_path` on its polyline.

Legs that start at a task station leave with a free heading (the heading the robot
arrives with depends on the previous leg, which the table cannot know). The turn at
the station is bounded instead: `depart_bound[i, j]` is the largest rotation from any
heading the robot can arrive at station i with (over all legs of the table) to the
first heading of leg i -> j, so `time + depart_bound` never underestimates the real
leg time and a schedule built on it stays inside its windows when driven.

Searches are cached per (roadmap, kinematics, source) and resumable: a replan that
needs more targets continues the heap where the last search stopped, so the
dispatcher's frequent replans pay only for robot poses that moved.
"""

from __future__ import annotations

import heapq
import math
import threading
import weakref
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner.errors import RoadmapError
from planner.metrics import path_metrics
from planner.motion import HEADING_EPS, rotation_time, run_time
from planner.problem import RoadmapLike
from schemas.config import Kinematics

TWO_PI = 2.0 * math.pi
SNAP_EPS = 1e-6  # m; a start pose closer than this to its node is on the node


def stop_penalty(kin: Kinematics) -> float:
    """Seconds a rest-to-rest run loses against cruising at max speed: v/(2a) + v/(2d)."""
    v = kin.max_speed
    return v / (2 * kin.max_accel) + v / (2 * kin.max_decel)


def _turn(a: float, b: float) -> float:
    """Absolute smallest rotation from heading a to heading b (both in (-pi, pi])."""
    d = abs(b - a)
    return TWO_PI - d if d > math.pi else d


class _Lattice:
    """The roadmap as directed-edge arrays (the states of the augmented graph)."""

    def __init__(self, roadmap: RoadmapLike) -> None:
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


def _transitions(lat: _Lattice, kin: Kinematics) -> list[list[tuple[int, float]]]:
    """trans[e]: (f, cost) for every edge f leaving head(e): drive f, turning first."""
    speed, rate, stop = kin.max_speed, kin.rotation_rate, stop_penalty(kin)
    drive = [length / speed for length in lat.length]
    out: list[list[tuple[int, float]]] = []
    for e in range(len(lat.head)):
        he = lat.heading[e]
        row = []
        for f in lat.out[lat.head[e]]:
            dh = _turn(he, lat.heading[f])
            row.append((f, drive[f] + (dh / rate + stop if dh > HEADING_EPS else 0.0)))
        out.append(row)
    return out


class _Search:
    """A resumable Dijkstra over directed-edge states from one source."""

    def __init__(self, lat: _Lattice, kin: Kinematics, source: int,
                 start_heading: float | None, connector: float,
                 trans: list[list[tuple[int, float]]]) -> None:
        self.lat = lat
        self.trans = trans
        self.source = source
        self.speed = kin.max_speed
        self.rate = kin.rotation_rate
        self.stop = stop_penalty(kin)
        n_states = len(lat.head)
        self.dist = [math.inf] * n_states
        self.pred = [-1] * n_states
        self.done = [False] * n_states
        # node -> the first settled state reaching it (its fastest arrival)
        self.best: dict[int, int] = {source: -1}
        self.heap: list[tuple[float, int]] = []
        if start_heading is None:
            base, h0, moved = 0.0, None, False
        else:
            base, h0, moved = 0.0, start_heading, connector > SNAP_EPS
        for f in lat.out[source]:
            c = base + lat.length[f] / self.speed
            if h0 is not None:
                dh = _turn(h0, lat.heading[f])
                if dh > HEADING_EPS:
                    # A robot already moving along its connector must stop to turn.
                    c += dh / self.rate + (self.stop if moved else 0.0)
            if c < self.dist[f]:
                self.dist[f] = c
                heapq.heappush(self.heap, (c, f))

    def settle(self, targets: set[int]) -> None:
        """Run until every target node has its fastest arrival (or the heap is empty)."""
        missing = {t for t in targets if t not in self.best}
        if not missing:
            return
        dist, pred, done, best, heap = self.dist, self.pred, self.done, self.best, self.heap
        head, trans = self.lat.head, self.trans
        pop, push = heapq.heappop, heapq.heappush
        while heap and missing:
            d, e = pop(heap)
            if done[e]:
                continue
            done[e] = True
            v = head[e]
            if v not in best:
                best[v] = e
                missing.discard(v)
            for f, c in trans[e]:
                nd = d + c
                if nd < dist[f]:
                    dist[f] = nd
                    pred[f] = e
                    push(heap, (nd, f))

    def node_path(self, target: int) -> list[int] | None:
        e = self.best.get(target)
        if e is None:
            return None
        path = [target]
        while e != -1:
            path.append(self.lat.tail[e])
            e = self.pred[e]
        path.reverse()
        if target == self.source:
            return [self.source]
        return path


class _RoadmapCache:
    """Lattice arrays and searches of one roadmap."""

    def __init__(self, roadmap: RoadmapLike) -> None:
        self.lattice = _Lattice(roadmap)
        self.searches: dict[tuple[object, ...], _Search] = {}
        self.trans: dict[Kinematics, list[list[tuple[int, float]]]] = {}
        self.legs: dict[tuple[object, ...], Leg | None] = {}


_MAX_SEARCHES = 512  # per roadmap; robot poses change every replan, stations do not
_MAX_ROADMAPS = 8
_lock = threading.Lock()
# id(roadmap) -> (a way back to the roadmap, its cache). A weak reference where the
# roadmap allows one, so a dropped roadmap frees its searches; the identity check
# guards against a recycled id.
_caches: dict[int, tuple[object, _RoadmapCache]] = {}


def _cache_for(roadmap: RoadmapLike) -> _RoadmapCache:
    key = id(roadmap)
    with _lock:
        hit = _caches.get(key)
        if hit is not None:
            ref, cache = hit
            alive = ref() if isinstance(ref, weakref.ref) else ref
            if alive is roadmap:
                return cache
        cache = _RoadmapCache(roadmap)
        holder: object
        try:
            holder = weakref.ref(roadmap)
        except TypeError:
            holder = roadmap
        _caches[key] = (holder, cache)
        while len(_caches) > _MAX_ROADMAPS:
            _caches.pop(next(iter(_caches)))
        return cache


def clear_cache() -> None:
    """Forget every cached search (tests; or after a roadmap was mutated in place)."""
    with _lock:
        _caches.clear()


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


@dataclass(frozen=True)
class Leg:
    """The fastest path between two endpoints and what it costs."""

    nodes: tuple[int, ...]  # roadmap nodes, first to last
    xy: np.ndarray  # (k, 2) polyline, starting at the robot's pose for robot legs
    length: float  # m
    time: float  # s, exact (motion.time_path) from the leg's start heading
    turns: int  # f3 inside the leg (vertices over the threshold)
    turned: float  # rad, total |turn| at the leg's interior vertices
    f4: float  # eq. (4) inside the leg (planner.metrics)
    start_theta: float  # heading the robot has when the leg starts
    depart_heading: float | None  # heading of the first segment (None: zero length)
    arrive_heading: float | None  # heading of the last segment (None: zero length)


def endpoint_for_pose(roadmap: RoadmapLike, x: float, y: float, theta: float) -> Endpoint:
    return Endpoint(int(roadmap.nearest_node(x, y)), float(x), float(y), float(theta))


def endpoint_for_station(roadmap: RoadmapLike, name: str) -> Endpoint:
    node = int(roadmap.stations[name])
    p = roadmap.positions[node]
    return Endpoint(node, float(p[0]), float(p[1]), None)


def _search(cache: _RoadmapCache, kin: Kinematics, ep: Endpoint) -> _Search:
    lat = cache.lattice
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
        trans = cache.trans.get(kin)
        if trans is None:
            trans = cache.trans[kin] = _transitions(lat, kin)
        s = _Search(lat, kin, ep.node, h0, conn, trans)
        cache.searches[key] = s
    return s


def polyline_time(xy: np.ndarray, theta0: float, kin: Kinematics) -> float:
    """Duration of `planner.motion.time_path(xy, theta0, 0, kin)`, without the points.

    Same rules (zero-length steps skipped, collinear segments merged into one
    rest-to-rest run, rotation in place between runs) in plain floats: the leg
    table times hundreds of legs per plan.
    """
    t, theta = 0.0, theta0
    run = 0.0
    run_h: float | None = None
    for k in range(len(xy) - 1):
        dx = float(xy[k + 1, 0] - xy[k, 0])
        dy = float(xy[k + 1, 1] - xy[k, 1])
        d = math.hypot(dx, dy)
        # motion.time_path's np.allclose(p_k, p_k+1) test for a repeated point.
        if abs(dx) <= 1e-8 + 1e-5 * abs(float(xy[k + 1, 0])) and \
                abs(dy) <= 1e-8 + 1e-5 * abs(float(xy[k + 1, 1])):
            if run_h is not None:
                t += run_time(run, kin)
                run, run_h = 0.0, None
            continue
        h = math.atan2(dy, dx)
        if run_h is not None and _turn(run_h, h) < HEADING_EPS:
            run += d
            continue
        if run_h is not None:
            t += run_time(run, kin)
        t += rotation_time(h - theta, kin)
        theta = h
        run, run_h = d, h
    if run_h is not None:
        t += run_time(run, kin)
    return t


def _make_leg(lat: _Lattice, src: Endpoint, nodes: list[int], kin: Kinematics,
              threshold: float) -> Leg:
    pts = [lat.pos[n] for n in nodes]
    if src.is_pose and math.hypot(pts[0][0] - src.x, pts[0][1] - src.y) > SNAP_EPS:
        pts.insert(0, (src.x, src.y))
    xy = np.asarray(pts, dtype=float).reshape(-1, 2)
    m = path_metrics(xy, threshold)
    d = np.diff(xy, axis=0)
    moving = d[np.linalg.norm(d, axis=1) > SNAP_EPS] if len(d) else d
    dep = math.atan2(moving[0, 1], moving[0, 0]) if len(moving) else None
    arr = math.atan2(moving[-1, 1], moving[-1, 0]) if len(moving) else None
    if src.theta is not None:
        theta0 = src.theta
    else:
        theta0 = dep if dep is not None else 0.0
    return Leg(tuple(nodes), xy, m.length, polyline_time(xy, theta0, kin), m.turns,
               m.turning_rad, m.f4, theta0, dep, arr)


def compute_legs(roadmap: RoadmapLike, sources: Sequence[Endpoint],
                 targets: Sequence[Endpoint], kin: Kinematics,
                 turn_threshold: float) -> list[list[Leg | None]]:
    """legs[i][j]: the fastest leg from sources[i] to targets[j] (None: unreachable)."""
    cache = _cache_for(roadmap)
    lat = cache.lattice
    want = {t.node for t in targets}
    for t in targets:
        if t.node not in lat.pos:
            raise RoadmapError(f"node {t.node}: not a node of the roadmap")
    out: list[list[Leg | None]] = []
    with _lock:
        for src in sources:
            s = _search(cache, kin, src)
            s.settle(want)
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


@dataclass(frozen=True)
class LegTable:
    """Legs between every pair of endpoints (robot starts first, then tasks).

    Arrays are (n, n) with n = len(endpoints); unreachable legs have inf time and
    length. Rows of robot starts are only meaningful towards tasks (nothing drives
    back to a start).
    """

    endpoints: tuple[Endpoint, ...]
    legs: tuple[tuple[Leg | None, ...], ...]
    length: np.ndarray
    time: np.ndarray
    turns: np.ndarray
    turned: np.ndarray
    f4: np.ndarray
    depart_bound: np.ndarray  # s; worst turn at a station before the leg (0 for poses)

    @property
    def reachable(self) -> np.ndarray:
        return np.isfinite(self.time)

    @property
    def travel(self) -> np.ndarray:
        """Leg time plus the departure-turn bound: never less than the driven time."""
        return self.time + self.depart_bound


def build_leg_table(roadmap: RoadmapLike, endpoints: Sequence[Endpoint], kin: Kinematics,
                    turn_threshold: float) -> LegTable:
    """All legs between `endpoints` for one robot kinematics."""
    eps = tuple(endpoints)
    n = len(eps)
    # Task endpoints that share a node share a row; poses need their own searches.
    legs = compute_legs(roadmap, eps, eps, kin, turn_threshold)
    length = np.full((n, n), np.inf)
    time = np.full((n, n), np.inf)
    turns = np.zeros((n, n))
    turned = np.zeros((n, n))
    f4 = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            leg = legs[i][j]
            if leg is not None:
                length[i, j] = leg.length
                time[i, j] = leg.time
                turns[i, j] = leg.turns
                turned[i, j] = leg.turned
                f4[i, j] = leg.f4
    # Headings a robot can have when it stands at each node (arrival of any leg, or
    # the start heading of a robot that starts there without moving).
    arrive: dict[int, list[float]] = {}
    for i in range(n):
        for j in range(n):
            leg = legs[i][j]
            if leg is None or i == j:
                continue
            h = leg.arrive_heading if leg.arrive_heading is not None else (
                eps[i].theta if eps[i].is_pose else None)
            if h is not None:
                arrive.setdefault(eps[j].node, []).append(h)
    bound = np.zeros((n, n))
    for i in range(n):
        if eps[i].is_pose:
            continue
        hs = np.asarray(arrive.get(eps[i].node, []), dtype=float)
        for j in range(n):
            leg = legs[i][j]
            if leg is None or leg.depart_heading is None or not len(hs):
                continue
            d = np.abs((leg.depart_heading - hs + math.pi) % TWO_PI - math.pi)
            worst = float(d.max())
            bound[i, j] = rotation_time(worst, kin) if worst > HEADING_EPS else 0.0
    return LegTable(eps, tuple(tuple(r) for r in legs), length, time, turns, turned, f4, bound)


__all__ = [
    "Endpoint", "Leg", "LegTable", "build_leg_table", "clear_cache", "compute_legs",
    "endpoint_for_pose", "endpoint_for_station", "polyline_time", "stop_penalty",
]
