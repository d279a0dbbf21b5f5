"""Turn-aware leg costs: rotation is never free, times agree with the motion model."""

from __future__ import annotations

import dataclasses
import gc
import math
import pickle
import weakref

import networkx as nx
import numpy as np
import pytest

from planner.legcache import LegCache
from planner.legs import (
    Endpoint,
    build_leg_table,
    compute_legs,
    endpoint_for_pose,
    endpoint_for_station,
    polyline_time,
    stop_penalty,
)
from planner.metrics import turning_angles
from planner.motion import rotation_time, run_time, time_path
from planner.roadmap import Roadmap
from schemas.config import Kinematics

THRESHOLD = math.pi / 8


class GridRoadmap:
    """A hand-built lattice roadmap (the RoadmapLike protocol) for small exact cases."""

    def __init__(self, cols: int, rows: int, step: float = 1.0, diagonal: bool = False,
                 blocked: frozenset[tuple[int, int]] = frozenset()) -> None:
        self.graph = nx.Graph()
        pos: list[tuple[float, float]] = []
        self.index: dict[tuple[int, int], int] = {}
        for i in range(cols):
            for j in range(rows):
                if (i, j) in blocked:
                    continue
                self.index[(i, j)] = len(pos)
                self.graph.add_node(len(pos), pos=(i * step, j * step))
                pos.append((i * step, j * step))
        moves = [(1, 0), (0, 1)] + ([(1, 1), (1, -1)] if diagonal else [])
        for (i, j), n in self.index.items():
            for di, dj in moves:
                m = self.index.get((i + di, j + dj))
                if m is not None:
                    self.graph.add_edge(n, m, length=step * math.hypot(di, dj))
        self.positions = np.asarray(pos, dtype=float)
        self.stations = {f"c{i}_{j}": n for (i, j), n in self.index.items()}
        self.leg_cache = LegCache()

    def nearest_node(self, x: float, y: float) -> int:
        d = np.hypot(self.positions[:, 0] - x, self.positions[:, 1] - y)
        return int(np.argmin(d))


def _leg(rm: GridRoadmap, src: Endpoint, dst: str, kin: Kinematics | None = None):
    leg = compute_legs(rm, [src], [endpoint_for_station(rm, dst)], kin or Kinematics(),
                       THRESHOLD)[0][0]
    assert leg is not None
    return leg


def test_turn_costs_more_than_straight_of_equal_length() -> None:
    """An L-shaped 4 m leg takes longer than a straight 4 m leg: a stop and a rotation."""
    rm = GridRoadmap(5, 5)
    kin = Kinematics()
    start = endpoint_for_station(rm, "c0_0")
    straight = _leg(rm, start, "c4_0", kin)
    corner = _leg(rm, start, "c2_2", kin)
    assert straight.length == pytest.approx(4.0)
    assert corner.length == pytest.approx(4.0)
    assert straight.turns == 0 and corner.turns == 1
    assert corner.turned == pytest.approx(math.pi / 2)
    assert straight.time == pytest.approx(run_time(4.0, kin))
    expected = run_time(2.0, kin) + rotation_time(math.pi / 2, kin) + run_time(2.0, kin)
    assert corner.time == pytest.approx(expected)
    assert corner.time > straight.time + rotation_time(math.pi / 2, kin) - 1e-9


def test_fewest_turns_among_equal_lengths() -> None:
    """Of the many shortest 4-connected paths to a diagonal corner, the leg turns once."""
    rm = GridRoadmap(6, 6)
    leg = _leg(rm, endpoint_for_station(rm, "c0_0"), "c5_5")
    assert leg.length == pytest.approx(10.0)
    angles = np.abs(turning_angles(leg.xy))
    assert np.count_nonzero(angles > 1e-9) == 1


class GraphRoadmap(GridRoadmap):
    """A roadmap from explicit points and edges; every node is a station named n<i>."""

    def __init__(self, points: list[tuple[float, float]], edges: list[tuple[int, int]]) -> None:
        self.graph = nx.Graph()
        for i, p in enumerate(points):
            self.graph.add_node(i, pos=p)
        for a, b in edges:
            self.graph.add_edge(a, b, length=math.dist(points[a], points[b]))
        self.positions = np.asarray(points, dtype=float)
        self.stations = {f"n{i}": i for i in range(len(points))}
        self.leg_cache = LegCache()


def test_slow_rotation_prefers_fewer_turns_over_shorter() -> None:
    """Cost is time: a zigzag (5.7 m, 3 turns) wins when rotating is quick, an L (8 m,
    2 turns) wins when rotating is slow."""
    pts = [(0.0, 0.0), (1.0, 1.0), (2.0, 0.0), (3.0, 1.0), (4.0, 0.0),
           (0.0, -2.0), (4.0, -2.0)]
    rm = GraphRoadmap(pts, [(0, 1), (1, 2), (2, 3), (3, 4), (0, 5), (5, 6), (6, 4)])
    src = endpoint_for_station(rm, "n0")
    fast = _leg(rm, src, "n4", Kinematics(rotation_rate=10.0))
    slow_kin = Kinematics(rotation_rate=0.05)
    slow = _leg(rm, src, "n4", slow_kin)
    assert fast.nodes == (0, 1, 2, 3, 4)
    assert slow.nodes == (0, 5, 6, 4)
    assert slow.time == pytest.approx(
        run_time(2.0, slow_kin) + run_time(4.0, slow_kin) + run_time(2.0, slow_kin)
        + 2 * rotation_time(math.pi / 2, slow_kin))


def test_start_heading_is_paid() -> None:
    """A robot facing away from its first run first turns around in place."""
    rm = GridRoadmap(5, 1)
    kin = Kinematics()
    ahead = _leg(rm, endpoint_for_pose(rm, 0.0, 0.0, 0.0), "c4_0", kin)
    behind = _leg(rm, endpoint_for_pose(rm, 0.0, 0.0, math.pi), "c4_0", kin)
    assert ahead.time == pytest.approx(run_time(4.0, kin))
    assert behind.time == pytest.approx(run_time(4.0, kin) + rotation_time(math.pi, kin))
    assert behind.start_theta == pytest.approx(math.pi)


def test_off_node_start_connects_to_nearest_node() -> None:
    """A start pose between nodes drives to its nearest node first (straight line)."""
    rm = GridRoadmap(5, 5)
    kin = Kinematics()
    leg = _leg(rm, endpoint_for_pose(rm, 0.3, 0.0, 0.0), "c3_0", kin)
    assert tuple(leg.xy[0]) == pytest.approx((0.3, 0.0))
    # Nearest node is (0, 0): back 0.3 m (a half-turn first), then the 3 m run.
    assert tuple(leg.xy[1]) == pytest.approx((0.0, 0.0))
    assert leg.length == pytest.approx(3.3)
    expected = rotation_time(math.pi, kin) + run_time(0.3, kin) + rotation_time(math.pi, kin) \
        + run_time(3.0, kin)
    assert leg.time == pytest.approx(expected)


@pytest.mark.parametrize("seed", range(5))
def test_polyline_time_equals_time_path(seed: int) -> None:
    """The leg table's fast timing equals motion.time_path on the same polyline."""
    rng = np.random.default_rng(seed)
    steps = rng.choice([-1.0, 0.0, 0.5, 1.0], size=(30, 2))
    steps[rng.random(30) < 0.2] = 0.0  # repeated points
    xy = np.cumsum(np.vstack([[3.0, 4.0], steps]), axis=0)
    kin = Kinematics(max_speed=1.5, max_accel=0.7, max_decel=1.3, rotation_rate=1.0)
    theta = float(rng.uniform(-math.pi, math.pi))
    assert polyline_time(xy, theta, kin) == pytest.approx(time_path(xy, theta, 0.0, kin)[-1].t)


def test_leg_time_bounded_by_search_cost() -> None:
    """Exact time <= length/v + (turns + 1) stops + rotations (the search's bound)."""
    rm = GridRoadmap(8, 8, diagonal=True, blocked=frozenset({(3, j) for j in range(1, 8)}))
    kin = Kinematics(max_accel=0.5)
    leg = _leg(rm, endpoint_for_station(rm, "c0_7"), "c7_7", kin)
    angles = np.abs(turning_angles(leg.xy))
    corners = angles[angles > 1e-9]
    bound = leg.length / kin.max_speed + (len(corners) + 1) * stop_penalty(kin) \
        + float(sum(rotation_time(a, kin) for a in corners))
    assert leg.time <= bound + 1e-9


def test_table_on_paper_map(paper_roadmap: Roadmap) -> None:
    """Every station pair of the paper map has a leg; travel covers the departure turn."""
    names = sorted(paper_roadmap.stations)[:8]
    robot = endpoint_for_pose(paper_roadmap, 2.75, 0.75, math.pi / 2)
    eps = [robot] + [endpoint_for_station(paper_roadmap, s) for s in names]
    kin = Kinematics()
    tab = build_leg_table(paper_roadmap, eps, kin, THRESHOLD)
    assert np.all(np.isfinite(tab.time))
    assert np.all(np.diag(tab.time)[1:] == 0)
    assert np.all(tab.travel >= tab.time)
    # The schedule's bound is the slowest departure over the headings a robot can
    # really stand at a station with, each leaving its best way: on average less than
    # a blind half-turn on top of the free-heading leg.
    bound = tab.depart_bound[1:, 1:]
    assert 0.0 < float(bound.mean()) < rotation_time(math.pi, kin)
    for i in range(len(eps)):
        for j in range(len(eps)):
            leg = tab.leg(i, j)
            assert leg is not None
            assert leg.nodes[0] == eps[i].node and leg.nodes[-1] == eps[j].node
            for a, b in zip(leg.nodes[:-1], leg.nodes[1:], strict=True):
                assert paper_roadmap.graph.has_edge(a, b)
    # Every heading-specific leg is within the bound the schedule uses.
    for (i, j, _), leg in tab.after.items():
        assert leg.time <= tab.travel[i, j] + 1e-9
        assert leg.nodes[0] == eps[i].node and leg.nodes[-1] == eps[j].node
    # The turn-aware length is never shorter than the plain shortest path.
    a, b = eps[1].node, eps[-1].node
    plain = nx.shortest_path_length(paper_roadmap.graph, a, b, weight="length")
    assert tab.length[1, -1] >= plain - 1e-9


def test_leg_after_pays_the_standing_heading() -> None:
    """Leaving a station facing away from the best free-heading path costs the turn."""
    rm = GridRoadmap(5, 1)
    kin = Kinematics()
    eps = [endpoint_for_pose(rm, 0.0, 0.0, 0.0), endpoint_for_station(rm, "c2_0"),
           endpoint_for_station(rm, "c4_0")]
    tab = build_leg_table(rm, eps, kin, THRESHOLD)
    east = tab.leg_after(1, 2, 0.0)
    west = tab.leg_after(1, 2, math.pi)
    assert east is not None and west is not None
    assert east.time == pytest.approx(run_time(2.0, kin))
    assert west.time == pytest.approx(run_time(2.0, kin) + rotation_time(math.pi, kin))
    # At c4_0 a robot only ever stands facing east (every way there is eastwards), so
    # going back to c2_0 always costs the half-turn; at c2_0 it may face east (from the
    # start) or west (back from c4_0), so the schedule's c2_0 -> c4_0 bound pays the
    # half-turn too, while the free-heading leg does not.
    assert tab.time[1, 2] == pytest.approx(run_time(2.0, kin))
    half = run_time(2.0, kin) + rotation_time(math.pi, kin)
    assert tab.travel[1, 2] == pytest.approx(half)
    assert tab.travel[2, 1] == pytest.approx(half)
    assert set(h for (i, _, h) in tab.after if i == 2) == {0}  # east only at c4_0


def test_searches_are_cached(paper_roadmap: Roadmap) -> None:
    """A second table over the same endpoints reuses the legs (the dispatcher replans often)."""
    eps = [endpoint_for_station(paper_roadmap, s) for s in sorted(paper_roadmap.stations)[:4]]
    first = build_leg_table(paper_roadmap, eps, Kinematics(), THRESHOLD)
    again = build_leg_table(paper_roadmap, eps, Kinematics(), THRESHOLD)
    assert again.legs[0][3] is first.legs[0][3]
    other = build_leg_table(paper_roadmap, eps, Kinematics(max_speed=2.0), THRESHOLD)
    assert other.time[0, 3] < first.time[0, 3]


def test_unreachable_leg_is_none() -> None:
    """Two components: legs across them do not exist (inf in the table)."""
    rm = GridRoadmap(5, 1, blocked=frozenset({(2, 0)}))
    eps = [endpoint_for_station(rm, "c0_0"), endpoint_for_station(rm, "c4_0")]
    tab = build_leg_table(rm, eps, Kinematics(), THRESHOLD)
    assert tab.leg(0, 1) is None
    assert not tab.reachable[0, 1] and tab.reachable[0, 0]


def test_leg_after_unforeseen_heading() -> None:
    """A heading the table never saw still yields the fastest leg (computed on demand)."""
    rm = GridRoadmap(5, 1)
    kin = Kinematics()
    eps = [endpoint_for_pose(rm, 0.0, 0.0, 0.0), endpoint_for_station(rm, "c2_0"),
           endpoint_for_station(rm, "c4_0")]
    tab = build_leg_table(rm, eps, kin, THRESHOLD)
    leg = tab.leg_after(1, 2, math.pi / 2)
    assert leg is not None
    assert leg.time == pytest.approx(rotation_time(math.pi / 2, kin) + run_time(2.0, kin))


def test_tasks_at_one_station_share_their_legs(paper_roadmap: Roadmap) -> None:
    """A table over endpoints with repeats (many tasks at a few stations) is the table of
    the distinct endpoints spread out: same arrays entry by entry, the same legs, and
    heading-specific legs found for any copy of a station."""
    names = sorted(paper_roadmap.stations)[:4]
    robot = endpoint_for_pose(paper_roadmap, 2.75, 0.75, math.pi / 2)
    distinct = [robot] + [endpoint_for_station(paper_roadmap, s) for s in names]
    pick = [0, 1, 2, 1, 3, 2, 4, 1]
    kin = Kinematics()
    small = build_leg_table(paper_roadmap, distinct, kin, THRESHOLD)
    big = build_leg_table(paper_roadmap, [distinct[k] for k in pick], kin, THRESHOLD)
    ix = np.ix_(pick, pick)
    for name in ("length", "time", "turns", "turned", "f4", "travel"):
        assert np.array_equal(getattr(big, name), getattr(small, name)[ix]), name
    for i, a in enumerate(pick):
        for j, b in enumerate(pick):
            assert big.leg(i, j) is small.leg(a, b)
    (a, b, hk), leg = next(iter(small.after.items()))
    i, j = pick.index(a), len(pick) - 1 - pick[::-1].index(b)  # other copies of a and b
    assert big.leg_after(i, j, hk / 1e6) is leg


def test_compiled_leg_terms_agree_with_the_metrics_module() -> None:
    """The table's f1/f3/turned/f4 of a leg (compiled) are `planner.metrics.path_metrics`'s
    to the last bit (plans must not change with the speed-up), on lattice polylines with
    repeated points (waits) and turns of every size."""
    from planner.legs import _leg_terms
    from planner.metrics import MIN_STEP, path_metrics

    rng = np.random.default_rng(0)
    for k in range(500):
        xy = np.round(rng.random((int(rng.integers(1, 40)), 2)) * 20) / 2
        if k % 3 == 0:
            xy = np.repeat(xy, 2, axis=0)
        want = path_metrics(xy, THRESHOLD)
        length, turns, turned, f4 = _leg_terms(np.ascontiguousarray(xy), THRESHOLD, MIN_STEP)
        assert (length, turns, turned, f4) == (want.length, want.turns, want.turning_rad,
                                               want.f4)


def test_a_robots_row_holds_the_terms_of_the_leg_built_on_demand(
        paper_roadmap: Roadmap) -> None:
    """Legs from robot poses are not built with the table, only their terms (compiled);
    the leg `leg(i, j)` builds later has exactly those terms, and its arrival heading
    is what the table's heading fixpoint started from."""
    names = sorted(paper_roadmap.stations)[:6]
    robots = [endpoint_for_pose(paper_roadmap, 2.8, 0.7, 1.3),
              endpoint_for_pose(paper_roadmap, 10.25, 5.4, -2.0)]
    eps = robots + [endpoint_for_station(paper_roadmap, s) for s in names]
    tab = build_leg_table(paper_roadmap, eps, Kinematics(), THRESHOLD)
    for i in range(len(robots)):
        assert all(leg is None for leg in tab.legs[i])
        for j in range(len(eps)):
            leg = tab.leg(i, j)
            assert leg is not None
            assert (leg.time, leg.length, leg.turns, leg.turned, leg.f4) == (
                tab.time[i, j], tab.length[i, j], tab.turns[i, j], tab.turned[i, j],
                tab.f4[i, j])
            assert tab.travel[i, j] == leg.time


def test_leg_cache_belongs_to_its_roadmap() -> None:
    """Two equal roadmaps never share cached legs, and a cache dies with its roadmap."""
    a, b = GridRoadmap(4, 4), GridRoadmap(4, 4)
    leg_a = _leg(a, endpoint_for_station(a, "c0_0"), "c3_3")
    assert a.leg_cache.legs and not b.leg_cache.legs and not b.leg_cache.searches
    leg_b = _leg(b, endpoint_for_station(b, "c0_0"), "c3_3")
    assert leg_b is not leg_a and leg_b.time == leg_a.time
    assert _leg(a, endpoint_for_station(a, "c0_0"), "c3_3") is leg_a  # its own cache hits
    gone = weakref.ref(a.leg_cache)
    del a, leg_a
    gc.collect()
    assert gone() is None


def test_roadmap_copies_start_with_an_empty_leg_cache(paper_roadmap: Roadmap) -> None:
    """A pickled (worker process) or rebuilt roadmap gets its own empty cache."""
    src = endpoint_for_station(paper_roadmap, sorted(paper_roadmap.stations)[0])
    dst = endpoint_for_station(paper_roadmap, sorted(paper_roadmap.stations)[1])
    compute_legs(paper_roadmap, [src], [dst], Kinematics(), THRESHOLD)
    assert paper_roadmap.leg_cache.legs
    for other in (pickle.loads(pickle.dumps(paper_roadmap)), dataclasses.replace(paper_roadmap)):
        assert other.leg_cache is not paper_roadmap.leg_cache
        assert not other.leg_cache.legs and other.leg_cache.lattice is None
