"""The roadmap graph (DESIGN.md "Planning model"): lattice waypoints where the robot can turn
in place, edges where its straight run is free, named stations snapped to nodes.

Robots turn in place at nodes, so a node is kept when the footprint's bounding
circle (radius r = bounding radius + clearance) is free; an edge is kept when the
disc swept from one node to the other (a capsule) is free. Most tests are decided
exactly by counting occupied cells in rectangles with a summed-area table (numpy,
all nodes at once); only the cases near obstacles that a rectangle cannot settle go
to python-fcl against the merged obstacle boxes.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import networkx as nx
import numpy as np

from planner.errors import RoadmapError
from planner.grid import OccupancyGrid
from planner.legcache import LegCache
from planner.obstacles import ObstacleMap, build_obstacles, disc_object, sweep_object
from schemas.config import Footprint
from schemas.mapspec import RoadmapSpec

# Rectangles are grown (for "surely free") or shrunk (for "surely blocked") by this
# much so float round-off near cell edges is never decided by the table; such cases
# go to fcl instead.
_EPS = 1e-7
# nearest_node() and station snapping look this many lattice steps around a point.
SEARCH_STEPS = 3


@dataclass
class Roadmap:
    """A roadmap over `grid` for robots with `footprint`; nodes are 0..N-1 with attr `pos`."""

    grid: OccupancyGrid
    graph: nx.Graph
    positions: np.ndarray  # (N, 2) world x, y of node i
    stations: dict[str, int]
    footprint: Footprint
    lattice: float
    radius: float = field(default=0.0)  # disc kept free at nodes (bounding radius + clearance)
    smoothing: str = "none"  # RoadmapSpec.smoothing: how planner.legs drives its legs
    leg_cache: LegCache = field(default_factory=LegCache, init=False, repr=False, compare=False)
    """planner.legs' searches on this roadmap: they live and die with it."""

    @property
    def node_count(self) -> int:
        return int(self.positions.shape[0])

    def nearest_node(self, x: float, y: float) -> int:
        """The node nearest to (x, y); RoadmapError when none lies within a few lattice steps."""
        if self.node_count == 0:
            raise RoadmapError("the roadmap has no nodes")
        d = np.hypot(self.positions[:, 0] - x, self.positions[:, 1] - y)
        i = int(np.argmin(d))
        limit = SEARCH_STEPS * self.lattice
        if d[i] > limit:
            raise RoadmapError(
                f"no roadmap node within {limit:g} m of ({x:.3f}, {y:.3f}) "
                f"(nearest is {d[i]:.3f} m away)"
            )
        return i

    def station_node(self, name: str) -> int:
        """The node station `name` is snapped to."""
        try:
            return self.stations[name]
        except KeyError:
            raise RoadmapError(
                f"unknown station {name!r} (the map has {len(self.stations)} stations)"
            ) from None

    def station_xy(self, name: str) -> tuple[float, float]:
        """Where a robot stands at station `name`: the position of its snapped node."""
        x, y = self.positions[self.station_node(name)]
        return float(x), float(y)

    def shortest_path(self, a: int, b: int) -> list[int]:
        """Nodes of a shortest path from a to b by edge `length` (A*, straight-line bound)."""
        for n in (a, b):
            if n not in self.graph:
                raise RoadmapError(f"node {n} is not in the roadmap (0..{self.node_count - 1})")
        pos = self.positions

        def h(u: int, v: int) -> float:
            return float(math.hypot(pos[u, 0] - pos[v, 0], pos[u, 1] - pos[v, 1]))

        try:
            return [int(n) for n in nx.astar_path(self.graph, a, b, heuristic=h, weight="length")]
        except nx.NetworkXNoPath:
            raise RoadmapError(f"no path from node {a} to node {b}") from None

    def path_xy(self, nodes: Sequence[int]) -> np.ndarray:
        """World coordinates (k, 2) of a node sequence."""
        return self.positions[np.asarray(list(nodes), dtype=np.int64)].reshape(-1, 2).copy()

    def path_length(self, nodes: Sequence[int]) -> float:
        xy = self.path_xy(nodes)
        return float(np.sum(np.hypot(*np.diff(xy, axis=0).T))) if len(xy) > 1 else 0.0

    def check_connected(self) -> None:
        """RoadmapError naming the stations outside the component holding most stations."""
        _raise_if_cut_off(self.graph, self.stations)


def _raise_if_cut_off(graph: nx.Graph, stations: dict[str, int]) -> None:
    if len(stations) < 2:
        return
    by_comp: dict[int, list[str]] = {}
    comp_of: dict[int, int] = {}
    for k, comp in enumerate(nx.connected_components(graph)):
        for n in comp:
            comp_of[n] = k
    for name, node in stations.items():
        by_comp.setdefault(comp_of[node], []).append(name)
    if len(by_comp) > 1:
        main = max(by_comp, key=lambda k: len(by_comp[k]))
        cut = sorted(n for k, names in by_comp.items() if k != main for n in names)
        raise RoadmapError(
            f"stations {', '.join(cut)} are cut off from the other stations on the roadmap"
        )


class _CellCounter:
    """Counts occupied cells meeting open world rectangles, for many rectangles at once.

    Outside the grid counts as occupied (a padding of `pad` cells), so a robot can
    never be placed off the map.
    """

    def __init__(self, grid: OccupancyGrid, pad: int) -> None:
        padded = np.pad(grid.occupied, pad, constant_values=True).astype(np.int32)
        self.table = np.zeros((padded.shape[0] + 1, padded.shape[1] + 1), dtype=np.int32)
        self.table[1:, 1:] = padded.cumsum(0).cumsum(1)
        self.pad = pad
        self.res = grid.resolution
        self.ox, self.oy = grid.origin
        self.shape = padded.shape

    def count(
        self, x0: np.ndarray, y0: np.ndarray, x1: np.ndarray, y1: np.ndarray
    ) -> np.ndarray:
        """Occupied cells meeting (x0, x1) x (y0, y1); windows are clipped to the padding."""
        res, p = self.res, self.pad
        c_lo = np.floor((x0 - self.ox) / res).astype(np.int64) + p
        c_hi = np.ceil((x1 - self.ox) / res).astype(np.int64) - 1 + p
        r_lo = np.floor((y0 - self.oy) / res).astype(np.int64) + p
        r_hi = np.ceil((y1 - self.oy) / res).astype(np.int64) - 1 + p
        rows, cols = self.shape
        c_lo, c_hi = np.clip(c_lo, 0, cols - 1), np.clip(c_hi, 0, cols - 1)
        r_lo, r_hi = np.clip(r_lo, 0, rows - 1), np.clip(r_hi, 0, rows - 1)
        t = self.table
        n = t[r_hi + 1, c_hi + 1] - t[r_lo, c_hi + 1] - t[r_hi + 1, c_lo] + t[r_lo, c_lo]
        # an empty window (lo > hi) meets no cell
        return np.where((c_hi >= c_lo) & (r_hi >= r_lo), n, 0)


def _lattice_axis(start: float, extent: float, step: float) -> np.ndarray:
    """Lattice coordinates centred in [start, start + extent]."""
    n = int(math.floor(extent / step + 1e-9))
    if n < 1:
        return np.zeros(0)
    first = start + (extent - (n - 1) * step) / 2
    return first + step * np.arange(n)


def _free_nodes(
    xs: np.ndarray, ys: np.ndarray, r: float, counter: _CellCounter, obstacles: ObstacleMap
) -> np.ndarray:
    """Mask (len(ys), len(xs)) of lattice points whose disc of radius r is free."""
    gx, gy = np.meshgrid(xs, ys)
    sure_free = counter.count(gx - r - _EPS, gy - r - _EPS, gx + r + _EPS, gy + r + _EPS) == 0
    h = r / math.sqrt(2) - _EPS  # the square inscribed in the disc
    sure_blocked = counter.count(gx - h, gy - h, gx + h, gy + h) > 0
    free = sure_free.copy()
    for i, j in zip(*np.nonzero(~sure_free & ~sure_blocked), strict=True):
        free[i, j] = not obstacles.collides(disc_object(float(gx[i, j]), float(gy[i, j]), r))
    return free


def _free_edges(
    pa: np.ndarray, pb: np.ndarray, r: float, counter: _CellCounter, obstacles: ObstacleMap
) -> np.ndarray:
    """Mask of edges a->b whose swept disc is free, given that both end discs are free."""
    ax, ay, bx, by = pa[:, 0], pa[:, 1], pb[:, 0], pb[:, 1]
    lo_x, hi_x = np.minimum(ax, bx), np.maximum(ax, bx)
    lo_y, hi_y = np.minimum(ay, by), np.maximum(ay, by)
    # the capsule's bounding box is empty: surely free
    free = counter.count(lo_x - r - _EPS, lo_y - r - _EPS, hi_x + r + _EPS, hi_y + r + _EPS) == 0
    undecided = ~free
    horiz = np.abs(ay - by) < 1e-12
    vert = np.abs(ax - bx) < 1e-12
    # axis-aligned edges: the swept rectangle is itself a window, so the table decides
    for mask, (x0, y0, x1, y1) in (
        (horiz, (lo_x, ay - r, hi_x, ay + r)),
        (vert, (ax - r, lo_y, ax + r, hi_y)),
    ):
        m = undecided & mask
        grown = counter.count(x0 - _EPS, y0 - _EPS, x1 + _EPS, y1 + _EPS) == 0
        shrunk = counter.count(x0 + _EPS, y0 + _EPS, x1 - _EPS, y1 - _EPS) > 0
        free |= m & grown
        undecided &= ~(m & (grown | shrunk))
    # an occupied cell inside the square inscribed in the midpoint's disc blocks any edge
    mx, my = (ax + bx) / 2, (ay + by) / 2
    h = r / math.sqrt(2) - _EPS
    undecided &= counter.count(mx - h, my - h, mx + h, my + h) == 0
    for k in np.flatnonzero(undecided):
        sweep = sweep_object(float(ax[k]), float(ay[k]), float(bx[k]), float(by[k]), r)
        free[k] = not obstacles.collides(sweep)
    return free


def _segment_free(
    obstacles: ObstacleMap, a: tuple[float, float], b: tuple[float, float], r: float
) -> bool:
    if obstacles.collides(disc_object(a[0], a[1], r)):
        return False
    if math.hypot(b[0] - a[0], b[1] - a[1]) < 1e-12:
        return True
    return not obstacles.collides(sweep_object(a[0], a[1], b[0], b[1], r))


def _snap(
    name: str,
    xy: tuple[float, float],
    positions: np.ndarray,
    allowed: np.ndarray | None,
    r: float,
    lattice: float,
    obstacles: ObstacleMap,
) -> int:
    """Nearest node (among `allowed`) reachable from the station by a straight free run."""
    x, y = xy
    if obstacles.collides(disc_object(x, y, r)):
        raise RoadmapError(
            f"station {name} at ({x:.3f}, {y:.3f}): a robot (radius {r:.3f} m) cannot stand "
            "there, the map is occupied around it"
        )
    d = np.hypot(positions[:, 0] - x, positions[:, 1] - y)
    limit = (SEARCH_STEPS + 1) * lattice
    cand = np.flatnonzero(d <= limit)
    if allowed is not None:
        cand = cand[allowed[cand]]
    for i in cand[np.argsort(d[cand], kind="stable")]:
        p = (float(positions[i, 0]), float(positions[i, 1]))
        if _segment_free(obstacles, p, (x, y), r):
            return int(i)
    raise RoadmapError(
        f"station {name} at ({x:.3f}, {y:.3f}): no roadmap node within {limit:g} m is reachable "
        "in a straight free line"
    )


def build_roadmap(
    grid: OccupancyGrid, footprint: Footprint, spec: RoadmapSpec | None = None
) -> Roadmap:
    """Build the roadmap of `grid` for `footprint` and snap `grid.stations` to it.

    Keeps the connected component holding the stations (the largest one when the
    map has no stations); RoadmapError names a station that cannot be snapped or
    that lies in another component.
    """
    spec = spec or RoadmapSpec()
    r = footprint.bounding_radius + spec.clearance_m
    step = spec.lattice_m
    ox, oy = grid.origin
    xs = _lattice_axis(ox, grid.width_m, step)
    ys = _lattice_axis(oy, grid.height_m, step)
    if xs.size == 0 or ys.size == 0:
        raise RoadmapError(
            f"lattice_m={step:g} is larger than the map ({grid.width_m:g} x {grid.height_m:g} m)"
        )
    obstacles = build_obstacles(grid, bounded=True)
    counter = _CellCounter(grid, pad=math.ceil((r + 2 * step) / grid.resolution) + 2)

    free = _free_nodes(xs, ys, r, counter, obstacles)
    index = np.full(free.shape, -1, dtype=np.int64)
    index[free] = np.arange(int(free.sum()))
    gx, gy = np.meshgrid(xs, ys)
    positions = np.stack([gx[free], gy[free]], axis=1)

    offsets = [(0, 1), (1, 0)] + ([(1, 1), (1, -1)] if spec.connectivity == 8 else [])
    edge_parts: list[np.ndarray] = []
    ny, nx_ = free.shape
    for di, dj in offsets:
        i0, i1 = 0, ny - di
        j0, j1 = max(0, -dj), nx_ - max(0, dj)
        a = index[i0:i1, j0:j1]
        b = index[i0 + di : i1 + di, j0 + dj : j1 + dj]
        both = (a >= 0) & (b >= 0)
        pairs = np.stack([a[both], b[both]], axis=1)
        ok = _free_edges(positions[pairs[:, 0]], positions[pairs[:, 1]], r, counter, obstacles)
        edge_parts.append(pairs[ok])
    edges = np.concatenate(edge_parts) if edge_parts else np.zeros((0, 2), dtype=np.int64)
    lengths = np.hypot(*(positions[edges[:, 1]] - positions[edges[:, 0]]).T)

    graph = nx.Graph()
    graph.add_nodes_from(range(len(positions)))
    graph.add_weighted_edges_from(
        zip(edges[:, 0].tolist(), edges[:, 1].tolist(), lengths.tolist(), strict=True),
        weight="length",
    )

    stations = {
        name: _snap(name, xy, positions, None, r, step, obstacles)
        for name, xy in grid.stations.items()
    }
    keep = _main_component(graph, stations.values())
    if keep is not None and len(keep) < graph.number_of_nodes():
        allowed = np.zeros(len(positions), dtype=bool)
        allowed[list(keep)] = True
        cut: list[str] = []
        for name, node in stations.items():
            if not allowed[node]:
                try:
                    stations[name] = _snap(
                        name, grid.stations[name], positions, allowed, r, step, obstacles
                    )
                except RoadmapError:
                    cut.append(name)
        if cut:
            raise RoadmapError(
                f"stations {', '.join(sorted(cut))} are cut off from the other stations on "
                "the roadmap (no free path for the robot)"
            )
        old = np.flatnonzero(allowed)
        renumber = {int(o): k for k, o in enumerate(old)}
        graph = nx.relabel_nodes(graph.subgraph(old.tolist()), renumber, copy=True)
        positions = positions[old]
        stations = {name: renumber[n] for name, n in stations.items()}
    nx.set_node_attributes(
        graph, {i: (float(p[0]), float(p[1])) for i, p in enumerate(positions)}, "pos"
    )
    return Roadmap(grid, graph, positions, stations, footprint, step, r, spec.smoothing)


def _main_component(graph: nx.Graph, station_nodes: Iterable[int]) -> set[int] | None:
    """The component holding most stations (ties: the larger), or the largest without stations."""
    comps = list(nx.connected_components(graph))
    if not comps:
        return None
    nodes = list(station_nodes)
    return max(comps, key=lambda c: (sum(1 for n in nodes if n in c), len(c)))


__all__ = ["SEARCH_STEPS", "Roadmap", "build_roadmap"]
