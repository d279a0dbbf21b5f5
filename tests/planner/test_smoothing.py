"""Any-angle shortcuts of roadmap legs (`[roadmap] smoothing = "shortcut"`, issue 20 stage 1)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from planner.footprint import footprint_object
from planner.grid import OccupancyGrid
from planner.legs import Leg, build_leg_table, compute_legs, endpoint_for_pose, endpoint_for_station
from planner.metrics import path_metrics
from planner.motion import time_path
from planner.obstacles import ObstacleMap, build_obstacles, disc_object, sweep_object
from planner.roadmap import Roadmap, build_roadmap
from planner.smoothing import shortcut, shortcut_grid
from schemas.config import FleetConfig, Footprint, Kinematics
from schemas.mapspec import RoadmapSpec

THRESHOLD = math.pi / 8
KIN = Kinematics()
# Robot poses in the paper map's aisles (x, y, heading), off the lattice.
POSES = ((1.3, 1.1, 0.4), (10.2, 4.45, -2.0), (17.7, 15.6, math.pi / 2), (5.05, 9.9, 3.0))


@pytest.fixture(scope="module")
def smooth_roadmap(paper_grid: OccupancyGrid) -> Roadmap:
    return build_roadmap(paper_grid, Footprint(), RoadmapSpec(smoothing="shortcut"))


@pytest.fixture(scope="module")
def obstacles(paper_grid: OccupancyGrid) -> ObstacleMap:
    return build_obstacles(paper_grid, bounded=True)


def _station_pairs(rm: Roadmap) -> list[tuple[str, str]]:
    names = sorted(rm.stations)
    return [(a, b) for k, a in enumerate(names) for b in names[k + 1::3] if a != b]


def _fcl_clear(obs: ObstacleMap, fp: Footprint, r: float, xy: np.ndarray,
               theta0: float) -> bool:
    """Independently of planner.smoothing: the robot's disc at every vertex and the capsule
    along every segment miss the map, and so does the footprint itself, every 5 cm along
    each segment at its heading and every 0.1 rad of each turn in place."""
    theta = theta0
    for k in range(len(xy)):
        x, y = float(xy[k, 0]), float(xy[k, 1])
        if obs.collides(disc_object(x, y, r)):
            return False
        if k + 1 == len(xy):
            break
        bx, by = float(xy[k + 1, 0]), float(xy[k + 1, 1])
        h = math.atan2(by - y, bx - x)
        if obs.collides(sweep_object(x, y, bx, by, r)):
            return False
        turn = math.remainder(h - theta, 2 * math.pi)
        for a in np.linspace(0.0, 1.0, max(2, math.ceil(abs(turn) / 0.1) + 1)):
            if obs.collides(footprint_object(fp, x, y, theta + a * turn)):
                return False
        n = max(2, math.ceil(math.hypot(bx - x, by - y) / 0.05) + 1)
        for t in np.linspace(0.0, 1.0, n):
            if obs.collides(footprint_object(fp, x + t * (bx - x), y + t * (by - y), h)):
                return False
        theta = h
    return True


def _legs(rm: Roadmap) -> list[Leg]:
    """Station-to-station legs and legs from robot poses to stations, all reachable."""
    names = sorted(rm.stations)
    pairs = _station_pairs(rm)
    out: list[Leg] = []
    for a, b in pairs:
        leg = compute_legs(rm, [endpoint_for_station(rm, a)], [endpoint_for_station(rm, b)],
                           KIN, THRESHOLD)[0][0]
        assert leg is not None
        out.append(leg)
    poses = [endpoint_for_pose(rm, *p) for p in POSES]
    for row in compute_legs(rm, poses, [endpoint_for_station(rm, n) for n in names[::2]], KIN,
                            THRESHOLD):
        out.extend(leg for leg in row if leg is not None)
    return out


def test_shortcut_legs_are_clear_by_an_fcl_sweep(smooth_roadmap: Roadmap,
                                                 obstacles: ObstacleMap) -> None:
    """Every shortcut leg keeps the robot's disc, capsule and footprint off the map (fcl)."""
    legs = _legs(smooth_roadmap)
    assert len(legs) > 40
    for leg in legs:
        assert _fcl_clear(obstacles, Footprint(), smooth_roadmap.radius, leg.xy,
                          leg.start_theta), leg.xy


def test_shortcut_is_never_longer_and_turns_less(paper_roadmap: Roadmap,
                                                 smooth_roadmap: Roadmap) -> None:
    """Against the lattice leg between the same endpoints: never longer, fewer vertices,
    fewer f3 turns and less turning in all; endpoints kept. (Only some 10 % fewer turns on
    this map: the turn-aware search already keeps a leg's corners few, and going round a
    shelf end takes a corner either way; benchmarks/smoothing.py measures plans.)"""
    lattice, cut = _legs(paper_roadmap), _legs(smooth_roadmap)
    assert len(lattice) == len(cut)
    for a, b in zip(lattice, cut, strict=True):
        assert a.nodes == b.nodes  # the same search: the shortcut only post-processes
        assert b.length <= a.length + 1e-12
        assert len(b.xy) <= len(a.xy)
        np.testing.assert_array_equal(b.xy[0], a.xy[0])
        np.testing.assert_array_equal(b.xy[-1], a.xy[-1])
    assert sum(b.turns for b in cut) < sum(a.turns for a in lattice)
    assert sum(b.turned for b in cut) < 0.95 * sum(a.turned for a in lattice)
    assert sum(b.length for b in cut) < sum(a.length for a in lattice)


def test_shortcut_keeps_start_pose_and_arrival_heading(smooth_roadmap: Roadmap) -> None:
    """A pose leg starts at the pose with its heading; arrive/depart headings are those of
    the shortcut's last and first segments, which is how the robot stands at the station."""
    rm = smooth_roadmap
    poses = [endpoint_for_pose(rm, *p) for p in POSES]
    target = endpoint_for_station(rm, sorted(rm.stations)[3])
    for src, (x, y, th) in zip(poses, POSES, strict=True):
        leg = compute_legs(rm, [src], [target], KIN, THRESHOLD)[0][0]
        assert leg is not None
        assert tuple(leg.xy[0]) == (x, y) and leg.start_theta == th
        assert tuple(leg.xy[-1]) == tuple(rm.positions[target.node])
        d0, d1 = leg.xy[1] - leg.xy[0], leg.xy[-1] - leg.xy[-2]
        assert leg.depart_heading == math.atan2(d0[1], d0[0])
        assert leg.arrive_heading == math.atan2(d1[1], d1[0])
        timed = time_path(leg.xy, th, 0.0, KIN)
        assert timed[-1].theta == leg.arrive_heading
        assert math.isclose(timed[-1].t, leg.time, rel_tol=1e-12)


def test_table_terms_are_the_shortcut_polylines(smooth_roadmap: Roadmap) -> None:
    """The table's time, f1, f3 and f4 (compiled pose rows and station legs) are those of
    the polyline the plan carries, recomputed by planner.metrics and planner.motion; the
    schedule's travel bounds every heading-specific leg."""
    rm = smooth_roadmap
    names = sorted(rm.stations)[::3]
    eps = [endpoint_for_pose(rm, *p) for p in POSES] + [endpoint_for_station(rm, n)
                                                        for n in names]
    tab = build_leg_table(rm, eps, KIN, THRESHOLD)
    checked = 0
    for i in range(len(eps)):
        for j in range(len(POSES), len(eps)):
            leg = tab.leg(i, j)
            if leg is None or i == j:
                continue
            m = path_metrics(leg.xy, THRESHOLD)
            assert tab.length[i, j] == m.length
            assert tab.turns[i, j] == m.turns
            assert tab.f4[i, j] == m.f4
            assert math.isclose(tab.time[i, j],
                                time_path(leg.xy, leg.start_theta, 0.0, KIN)[-1].t,
                                rel_tol=1e-12)
            checked += 1
    assert checked > 20
    assert tab.after
    for (i, j, _), leg in tab.after.items():
        assert leg.time <= tab.travel[i, j]


def test_none_leaves_legs_on_the_lattice(paper_grid: OccupancyGrid,
                                         paper_roadmap: Roadmap) -> None:
    """smoothing = "none" (the default) drives the lattice: every point is a node (or the
    robot's pose), as the roadmap built without a spec."""
    assert RoadmapSpec().smoothing == "none" and paper_roadmap.smoothing == "none"
    explicit = build_roadmap(paper_grid, Footprint(), RoadmapSpec(smoothing="none"))
    for a, b in zip(_legs(paper_roadmap), _legs(explicit), strict=True):
        np.testing.assert_array_equal(a.xy[-len(a.nodes):], paper_roadmap.positions[list(a.nodes)])
        assert a.xy.tobytes() == b.xy.tobytes() and a.time == b.time


def test_shortcut_of_a_corner_in_free_space_and_around_a_wall() -> None:
    """In the open an L becomes one segment; a wall in the way keeps the corner."""
    free = OccupancyGrid(np.zeros((60, 60), dtype=bool), 0.1)
    path = np.array([[1.0, 1.0], [1.5, 1.0], [2.0, 1.0], [2.0, 1.5], [2.0, 2.0]])
    np.testing.assert_array_equal(shortcut(shortcut_grid(free, 0.36), path), path[[0, -1]])
    occ = np.zeros((60, 60), dtype=bool)
    occ[10:20, 20:30] = True  # x 2.0-3.0, y 1.0-2.0: inside the corner of a path around it
    walled = OccupancyGrid(occ, 0.1)
    around = np.array([[1.0, 0.5], [3.5, 0.5], [3.5, 3.0]])
    out = shortcut(shortcut_grid(walled, 0.36), around)
    np.testing.assert_array_equal(out, around)
    # and the map's edge counts as a wall: nothing is cut closer than the disc to it
    edge = np.array([[0.5, 0.5], [0.5, 5.5], [5.5, 5.5]])
    assert len(shortcut(shortcut_grid(free, 0.36), edge)) == 2
    np.testing.assert_array_equal(shortcut(shortcut_grid(free, 0.6), edge), edge)


def test_config_accepts_the_three_modes_and_refuses_others() -> None:
    """`[roadmap] smoothing`: "none" by default, "shortcut" and "blend" accepted, anything
    else refused with a message naming the field."""
    robots = [{"robot_id": "r1", "start": "dock1"}]
    assert FleetConfig.model_validate({"robots": robots}).roadmap.smoothing == "none"
    for mode in ("shortcut", "blend"):
        cfg = FleetConfig.model_validate({"robots": robots, "roadmap": {"smoothing": mode}})
        assert cfg.roadmap.smoothing == mode
    with pytest.raises(ValidationError, match=r"roadmap\.smoothing"):
        FleetConfig.model_validate({"robots": robots, "roadmap": {"smoothing": "clothoid"}})
