"""Roadmap: free nodes and edges (checked independently of fcl), snapping, connectivity."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest

from planner.errors import RoadmapError
from planner.grid import OccupancyGrid
from planner.movingai import read_movingai
from planner.roadmap import Roadmap, build_roadmap
from schemas.config import Footprint
from schemas.mapspec import RoadmapSpec
from tests.planner.conftest import (
    MAPF_MAPS,
    brute_clearance,
    cell_clearance,
    segment_clearance,
)

TOL = 1e-6


def _open_room(size: float = 6.0, res: float = 0.1) -> np.ndarray:
    n = int(round(size / res))
    occ = np.zeros((n, n), dtype=bool)
    occ[:2, :] = occ[-2:, :] = occ[:, :2] = occ[:, -2:] = True
    return occ


def test_every_node_footprint_is_free(paper_grid: OccupancyGrid, paper_roadmap: Roadmap) -> None:
    """Brute-force distance from every node to every occupied cell exceeds the bounding radius."""
    r = Footprint().bounding_radius
    d = brute_clearance(paper_grid, paper_roadmap.positions)
    assert paper_roadmap.node_count > 1000
    assert d.min() >= r - TOL


def test_every_free_lattice_point_is_a_node(
    paper_grid: OccupancyGrid, paper_roadmap: Roadmap
) -> None:
    """No lattice point with room for the robot is dropped (the paper map has no pockets)."""
    r = Footprint().bounding_radius
    xs = np.arange(0.25, 20.0, 0.5)
    gx, gy = np.meshgrid(xs, xs)
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
    d = brute_clearance(paper_grid, pts)
    free = pts[d > r + TOL]
    have = {(round(x, 6), round(y, 6)) for x, y in paper_roadmap.positions}
    assert {(round(x, 6), round(y, 6)) for x, y in free} == have


def test_no_edge_crosses_an_obstacle(paper_grid: OccupancyGrid, paper_roadmap: Roadmap) -> None:
    """Every edge keeps the robot's radius from every occupied cell corner (exact sweep check)."""
    r = Footprint().bounding_radius
    e = np.array(list(paper_roadmap.graph.edges), dtype=int)
    d = segment_clearance(paper_grid, paper_roadmap.positions[e[:, 0]],
                          paper_roadmap.positions[e[:, 1]], r)
    assert d.min() >= r - TOL
    # and the check itself sees obstacles: a segment through a shelf is far below r
    assert segment_clearance(paper_grid, np.array([[5.0, 3.0]]), np.array([[5.0, 6.0]]), r)[0] == 0


def _pillar_grid(seed: int = 7) -> OccupancyGrid:
    """20 m x 20 m with 240 single-cell pillars: many edges blocked between two free nodes."""
    occ = _open_room(20.0)
    rng = np.random.default_rng(seed)
    occ[rng.integers(2, 198, 240), rng.integers(2, 198, 240)] = True
    return OccupancyGrid(occ, 0.1)


def test_edges_are_exactly_the_free_neighbour_pairs() -> None:
    """Among kept nodes, two lattice neighbours are joined exactly when the sweep is free."""
    grid = _pillar_grid()
    r = Footprint().bounding_radius
    rm = build_roadmap(grid, Footprint())
    assert brute_clearance(grid, rm.positions).min() >= r - TOL
    key = {(round(x / 0.5 - 0.5), round(y / 0.5 - 0.5)): i for i, (x, y) in enumerate(rm.positions)}
    pairs = [
        (i, key[(gx + dx, gy + dy)])
        for (gx, gy), i in key.items()
        for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1))
        if (gx + dx, gy + dy) in key
    ]
    a = np.array([rm.positions[i] for i, _ in pairs])
    b = np.array([rm.positions[j] for _, j in pairs])
    d = segment_clearance(grid, a, b, r)
    exact_free = d >= r - TOL
    assert (d[exact_free] > r - TOL).all()  # no pair sits on the boundary
    have = np.array([rm.graph.has_edge(i, j) for i, j in pairs])
    assert 60 < int((~exact_free).sum()) < len(pairs) // 4  # the map does block edges
    assert np.array_equal(have, exact_free)


def test_edges_are_lattice_steps_with_lengths(paper_roadmap: Roadmap) -> None:
    """Edges join 8-neighbours on the 0.5 m lattice, with `length` in metres; diagonals exist."""
    diag = 0
    for u, v, data in paper_roadmap.graph.edges(data=True):
        d = float(np.hypot(*(paper_roadmap.positions[u] - paper_roadmap.positions[v])))
        assert data["length"] == pytest.approx(d)
        assert d == pytest.approx(0.5) or d == pytest.approx(0.5 * math.sqrt(2))
        diag += d > 0.6
    assert diag > 1000
    for i, (x, y) in enumerate(paper_roadmap.positions):
        assert paper_roadmap.graph.nodes[i]["pos"] == (x, y)


def test_four_connected_has_no_diagonals(paper_grid: OccupancyGrid) -> None:
    """connectivity=4 gives only axis-aligned edges."""
    rm = build_roadmap(paper_grid, Footprint(), RoadmapSpec(connectivity=4))
    assert all(d["length"] == pytest.approx(0.5) for _, _, d in rm.graph.edges(data=True))


def test_stations_snap_to_reachable_nodes(
    paper_grid: OccupancyGrid, paper_roadmap: Roadmap
) -> None:
    """Every station snaps to a node within a lattice step, by a straight free line."""
    r = Footprint().bounding_radius
    assert set(paper_roadmap.stations) == set(paper_grid.stations)
    for name, (x, y) in paper_grid.stations.items():
        node = paper_roadmap.station_node(name)
        nx_, ny_ = paper_roadmap.positions[node]
        assert math.hypot(nx_ - x, ny_ - y) <= 0.5
        assert cell_clearance(paper_grid, np.array([[x, y]]), r + 0.2)[0] >= r - TOL
        d = segment_clearance(paper_grid, np.array([[x, y]]), np.array([[nx_, ny_]]), r)
        assert d[0] >= r - TOL
        assert paper_roadmap.station_xy(name) == (nx_, ny_)


def test_paper_roadmap_is_connected(paper_roadmap: Roadmap) -> None:
    """All nodes (hence all stations) are in one component; check_connected agrees."""
    assert nx.is_connected(paper_roadmap.graph)
    paper_roadmap.check_connected()


def test_shortest_path_follows_edges(paper_roadmap: Roadmap) -> None:
    """A path between two stations uses graph edges and is no shorter than the straight line."""
    a, b = paper_roadmap.station_node("dock1"), paper_roadmap.station_node("s16")
    path = paper_roadmap.shortest_path(a, b)
    assert path[0] == a and path[-1] == b
    assert all(paper_roadmap.graph.has_edge(u, v) for u, v in zip(path, path[1:], strict=False))
    xy = paper_roadmap.path_xy(path)
    assert xy.shape == (len(path), 2)
    straight = float(np.hypot(*(xy[-1] - xy[0])))
    length = paper_roadmap.path_length(path)
    assert straight <= length <= 1.5 * straight
    assert length == pytest.approx(nx.shortest_path_length(paper_roadmap.graph, a, b, "length"))


def test_nearest_node_and_errors(paper_roadmap: Roadmap) -> None:
    """nearest_node finds close nodes; far points and unknown stations are RoadmapErrors."""
    n = paper_roadmap.nearest_node(10.3, 1.1)
    assert np.hypot(*(paper_roadmap.positions[n] - [10.3, 1.1])) <= 0.5
    with pytest.raises(RoadmapError, match="no roadmap node within"):
        paper_roadmap.nearest_node(100.0, 100.0)
    with pytest.raises(RoadmapError, match="'nowhere'"):
        paper_roadmap.station_node("nowhere")


def test_build_does_not_mutate_grid(paper_grid: OccupancyGrid) -> None:
    """Building a roadmap leaves the grid's cells and stations as they were."""
    before = paper_grid.occupied.copy()
    stations = dict(paper_grid.stations)
    build_roadmap(paper_grid, Footprint(), RoadmapSpec(lattice_m=1.0))
    assert np.array_equal(paper_grid.occupied, before)
    assert dict(paper_grid.stations) == stations


def test_build_is_deterministic(paper_grid: OccupancyGrid, paper_roadmap: Roadmap) -> None:
    """Two builds give the same nodes, edges and station nodes."""
    again = build_roadmap(paper_grid, Footprint())
    assert np.array_equal(again.positions, paper_roadmap.positions)
    assert set(again.graph.edges) == set(paper_roadmap.graph.edges)
    assert again.stations == paper_roadmap.stations


def test_clearance_shrinks_the_roadmap(paper_grid: OccupancyGrid, paper_roadmap: Roadmap) -> None:
    """clearance_m inflates the disc: fewer nodes, all with the larger clearance."""
    rm = build_roadmap(paper_grid, Footprint(), RoadmapSpec(clearance_m=0.2))
    assert rm.node_count < paper_roadmap.node_count
    r = Footprint().bounding_radius + 0.2
    assert brute_clearance(paper_grid, rm.positions).min() >= r - TOL


def test_station_in_closed_box_is_named(tmp_path: object) -> None:
    """A station walled in (room inside, but no way out) is a RoadmapError naming it."""
    occ = _open_room(8.0)
    occ[30:61, 30:61] = True  # a closed box 3.1 m wide with a 2.9 m room inside
    occ[31:60, 31:60] = False
    grid = OccupancyGrid(occ, 0.1, (0.0, 0.0), {"inside": (4.5, 4.5), "a": (1.5, 1.5),
                                              "b": (6.5, 6.5)})
    with pytest.raises(RoadmapError, match="inside") as err:
        build_roadmap(grid, Footprint())
    assert "a," not in str(err.value) and "cut off" in str(err.value)


def test_station_in_small_closed_box_is_named() -> None:
    """A station in a box too small for any node is a RoadmapError naming it."""
    occ = _open_room(8.0)
    occ[35:46, 35:46] = True
    occ[36:45, 36:45] = False  # 0.9 m inside: the robot fits at the centre, no lattice node does
    grid = OccupancyGrid(occ, 0.1, (0.0, 0.0), {"boxed": (4.05, 4.05), "a": (1.5, 1.5)})
    with pytest.raises(RoadmapError, match="station boxed .*no roadmap node"):
        build_roadmap(grid, Footprint())


def test_station_inside_obstacle_is_named() -> None:
    """A station where the robot cannot stand is a RoadmapError naming it."""
    occ = _open_room(6.0)
    occ[25:35, 25:35] = True
    grid = OccupancyGrid(occ, 0.1, (0.0, 0.0), {"wall": (3.0, 3.0)})
    with pytest.raises(RoadmapError, match="station wall .*cannot stand"):
        build_roadmap(grid, Footprint())


def test_without_stations_keeps_largest_component() -> None:
    """With no stations, a small walled-off pocket is dropped and the rest kept."""
    occ = _open_room(8.0)
    occ[:, 60] = True  # a wall leaving a 1.8 m strip on the right
    grid = OccupancyGrid(occ, 0.1)
    rm = build_roadmap(grid, Footprint())
    assert nx.is_connected(rm.graph)
    assert rm.positions[:, 0].max() < 6.0
    assert sorted(rm.graph.nodes) == list(range(rm.node_count))


def test_circle_footprint_and_origin_offset() -> None:
    """A circle footprint on a map with a non-zero origin: nodes free and inside the map."""
    occ = _open_room(5.0)
    grid = OccupancyGrid(occ, 0.1, (-2.0, 3.0), {"p": (0.5, 5.5)})
    fp = Footprint(shape="circle", radius=0.3)
    rm = build_roadmap(grid, fp)
    assert brute_clearance(grid, rm.positions).min() >= 0.3 - TOL
    assert rm.positions[:, 0].min() > -2.0 and rm.positions[:, 1].min() > 3.0
    assert rm.station_xy("p") == pytest.approx((0.25, 5.25), abs=0.5)


@pytest.mark.skipif(not MAPF_MAPS.is_dir(), reason="../shared/benchmarks is absent")
def test_movingai_warehouse_roadmap_is_connected() -> None:
    """warehouse-10-20-10-2-1 at 1 m cells, a 0.4 m disc robot: every free cell is a node,
    the roadmap is connected and no diagonal cuts a shelf corner."""
    grid = read_movingai(MAPF_MAPS / "warehouse-10-20-10-2-1.map", resolution=1.0)
    fp = Footprint(shape="circle", radius=0.4)
    rm = build_roadmap(grid, fp, RoadmapSpec(lattice_m=1.0))
    assert nx.is_connected(rm.graph)
    assert rm.node_count == int((~grid.occupied).sum())
    for u, v in rm.graph.edges:
        (r0, c0), (r1, c1) = (grid.cell_of(*rm.positions[n]) for n in (u, v))
        if r0 != r1 and c0 != c1:  # octile rule: both side cells of a diagonal are free
            assert not grid.occupied[r0, c1] and not grid.occupied[r1, c0]
