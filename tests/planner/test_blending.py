"""Corner blending of roadmap legs (`[roadmap] smoothing = "blend"`, issue 20 stage 2).

The geometry of a blended path is checked here with its own arithmetic (the circle
through a move's two points with the move's curvature, from the chord), not with
planner.motion's, and every pose of it is swept against the map with python-fcl.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.blending import blend, radii
from planner.footprint import footprint_object
from planner.grid import OccupancyGrid
from planner.legs import Leg, build_leg_table, compute_legs, endpoint_for_pose, endpoint_for_station
from planner.metrics import path_metrics
from planner.motion import time_path
from planner.obstacles import ObstacleMap, build_obstacles
from planner.roadmap import Roadmap, build_roadmap
from planner.smoothing import shortcut, shortcut_grid
from schemas.config import Footprint, Kinematics
from schemas.mapspec import RoadmapSpec
from tests.curves import arc, move_poses

THRESHOLD = math.pi / 8
KIN = Kinematics()
# A robot that may turn tighter and faster than the default one (other radii).
AGILE = Kinematics(max_speed=1.5, max_curvature=4.0, max_lateral_accel=2.5, rotation_rate=3.0)
POSES = ((1.3, 1.1, 0.4), (10.2, 4.45, -2.0), (17.7, 15.6, math.pi / 2), (5.05, 9.9, 3.0))
STEP_M = 0.02  # the fcl sweep's spacing along a path
STEP_RAD = 0.05  # and around a turn in place


@pytest.fixture(scope="module")
def blend_roadmap(paper_grid: OccupancyGrid) -> Roadmap:
    return build_roadmap(paper_grid, Footprint(), RoadmapSpec(smoothing="blend"))


@pytest.fixture(scope="module")
def cut_roadmap(paper_grid: OccupancyGrid) -> Roadmap:
    return build_roadmap(paper_grid, Footprint(), RoadmapSpec(smoothing="shortcut"))


@pytest.fixture(scope="module")
def obstacles(paper_grid: OccupancyGrid) -> ObstacleMap:
    return build_obstacles(paper_grid, bounded=True)


def _arc(a: np.ndarray, b: np.ndarray, kappa: float) -> tuple[np.ndarray, float, float]:
    return arc(a, b, kappa)


def _poses(xy: np.ndarray, kappa: np.ndarray) -> list[list[tuple[float, float, float]]]:
    return move_poses(xy, kappa, STEP_M)


def _fcl_clear(obs: ObstacleMap, fp: Footprint, xy: np.ndarray, kappa: np.ndarray,
               theta0: float) -> bool:
    """The footprint, swept along every move at its tangent and turned in place wherever
    the heading jumps (at the start, at corners not blended), misses the map (fcl)."""
    theta = theta0
    for move in _poses(xy, kappa):
        x, y, h = move[0]
        turn = math.remainder(h - theta, 2 * math.pi)
        for a in np.linspace(0.0, 1.0, max(2, math.ceil(abs(turn) / STEP_RAD) + 1)):
            if obs.collides(footprint_object(fp, x, y, theta + a * turn)):
                return False
        for x, y, h in move:
            if obs.collides(footprint_object(fp, x, y, h)):
                return False
        theta = move[-1][2]
    return True


def _legs(rm: Roadmap, kin: Kinematics = KIN) -> list[Leg]:
    names = sorted(rm.stations)
    out: list[Leg] = []
    for k, a in enumerate(names):
        for b in names[k + 1::3]:
            leg = compute_legs(rm, [endpoint_for_station(rm, a)], [endpoint_for_station(rm, b)],
                               kin, THRESHOLD)[0][0]
            assert leg is not None
            out.append(leg)
    poses = [endpoint_for_pose(rm, *p) for p in POSES]
    for row in compute_legs(rm, poses, [endpoint_for_station(rm, n) for n in names[::2]], kin,
                            THRESHOLD):
        out.extend(leg for leg in row if leg is not None)
    return out


@pytest.mark.parametrize("kin", [KIN, AGILE], ids=["default", "agile"])
def test_blended_legs_are_clear_by_an_fcl_sweep(blend_roadmap: Roadmap, obstacles: ObstacleMap,
                                                kin: Kinematics) -> None:
    """Every blended leg on the paper map keeps the robot's footprint off the map, swept
    along its lines and arcs and turned wherever it turns in place (fcl); most legs
    have arcs."""
    legs = _legs(blend_roadmap, kin)
    assert len(legs) > 40
    curved = 0
    for leg in legs:
        assert leg.curvature is not None
        assert _fcl_clear(obstacles, Footprint(), leg.xy, leg.curvature, leg.start_theta), leg.xy
        curved += bool(np.any(leg.curvature != 0.0))
    assert curved > len(legs) // 2


@pytest.mark.parametrize("kin", [KIN, AGILE], ids=["default", "agile"])
def test_curvature_within_limits_and_tangents_meet(blend_roadmap: Roadmap,
                                                   kin: Kinematics) -> None:
    """No arc is tighter than max_curvature or turns half a circle; at every point where
    an arc begins or ends, the path's tangent runs on (no kink to turn in place)."""
    for leg in _legs(blend_roadmap, kin):
        xy, kappa = leg.xy, leg.curvature
        assert kappa is not None
        assert np.all(np.abs(kappa) <= kin.max_curvature * (1 + 1e-12))
        moves = _poses(xy, kappa)
        for k in range(1, len(moves)):
            if kappa[k] == 0.0 and kappa[k + 1] == 0.0:
                continue  # a corner that stays a turn in place
            end, start = moves[k - 1][-1][2], moves[k][0][2]
            assert abs(math.remainder(start - end, 2 * math.pi)) < 1e-6, (k, xy[k])
        for k in np.flatnonzero(kappa):
            assert abs(_arc(xy[k - 1], xy[k], kappa[k])[2]) < math.pi


def test_endpoints_and_headings_are_kept(blend_roadmap: Roadmap,
                                          cut_roadmap: Roadmap) -> None:
    """Against the shortcut leg between the same endpoints: the same first and last points
    (bit for bit) and start heading; the depart and arrive headings are the blended
    path's own first and last tangents, the shortcut's unless a corner next to an end
    was moved out to take its arc; never slower, hardly longer (a moved corner), and the
    same corners: f3 is the shortcut's."""
    cut, arcs = _legs(cut_roadmap), _legs(blend_roadmap)
    assert len(cut) == len(arcs)
    faster = same_heads = 0
    for a, b in zip(cut, arcs, strict=True):
        assert a.nodes == b.nodes
        np.testing.assert_array_equal(a.xy[[0, -1]], b.xy[[0, -1]])
        assert a.start_theta == b.start_theta or a.xy[0].tolist() != list(POSES[0][:2])
        moves = _poses(b.xy, b.curvature)
        assert b.depart_heading == pytest.approx(moves[0][0][2], abs=1e-9)
        assert b.arrive_heading == pytest.approx(moves[-1][-1][2], abs=1e-9)
        same_heads += (a.depart_heading, a.arrive_heading) == pytest.approx(
            (b.depart_heading, b.arrive_heading), abs=1e-9)
        assert b.length <= a.length + 0.01
        assert b.time <= a.time + 1e-9
        faster += b.time < a.time - 0.1
        assert b.turns == a.turns
    assert faster > len(cut) // 2 and same_heads > len(cut) * 3 // 4


def test_table_terms_are_the_driven_paths(blend_roadmap: Roadmap) -> None:
    """The table's time, f1, f3 and f4 (compiled pose rows and station legs alike) are those
    of the path the plan carries, by planner.motion.time_path and planner.metrics'
    corners; the schedule's travel bounds every heading-specific leg."""
    rm = blend_roadmap
    eps = [endpoint_for_pose(rm, *p) for p in POSES] + [endpoint_for_station(rm, n)
                                                        for n in sorted(rm.stations)[::3]]
    tab = build_leg_table(rm, eps, KIN, THRESHOLD)
    checked = 0
    for i in range(len(eps)):
        for j in range(len(POSES), len(eps)):
            leg = tab.leg(i, j)
            if leg is None or i == j:
                continue
            m = path_metrics(leg.xy, THRESHOLD, curvature=leg.curvature)
            assert tab.length[i, j] == pytest.approx(m.length, abs=1e-9)
            assert tab.turns[i, j] == m.turns
            assert tab.f4[i, j] == pytest.approx(m.f4, abs=1e-9)
            timed = time_path(leg.xy, leg.start_theta, 0.0, KIN, curvature=leg.curvature)
            assert tab.time[i, j] == pytest.approx(timed[-1].t, rel=1e-12)
            checked += 1
    assert checked > 20
    for (i, j, _), leg in tab.after.items():
        assert leg.time <= tab.travel[i, j]


def _grid(walls: list[tuple[float, float, float, float]]) -> OccupancyGrid:
    occ = np.zeros((80, 80), dtype=bool)
    for x0, y0, x1, y1 in walls:
        occ[round(y0 * 10):round(y1 * 10), round(x0 * 10):round(x1 * 10)] = True
    return OccupancyGrid(occ, 0.1)


def test_an_open_corner_takes_the_full_speed_radius_and_a_tight_one_less() -> None:
    """Round an L: in the open, at the radius driven at full speed (1 m for the default
    robot); with a wall inside the corner, a tighter arc that stays clear of it; with a
    wall hugging the corner's inside, the corner moved out until an arc fits; all clear
    of the walls by an fcl sweep."""
    path = np.array([[1.0, 1.0], [5.0, 1.0], [5.0, 5.0]])
    r_min, r_fast = radii(KIN)
    assert (r_min, r_fast) == (0.5, 1.0)

    def blended(walls: list[tuple[float, float, float, float]]) -> tuple[float, np.ndarray]:
        grid = _grid(walls)
        xy, kappa = blend(shortcut_grid(grid, 0.36), path, KIN)
        np.testing.assert_array_equal(xy[[0, -1]], path[[0, -1]])
        assert _fcl_clear(build_obstacles(grid, bounded=True), Footprint(), xy, kappa, 0.0)
        arcs = kappa[kappa != 0.0]
        return (0.0 if not len(arcs) else float(1.0 / abs(arcs[0]))), xy

    assert blended([])[0] == pytest.approx(r_fast)
    tight = blended([(4.0, 1.8, 4.6, 2.4)])[0]  # inside the corner, 0.4-1.0 m off each leg
    assert r_min <= tight < r_fast
    r, xy = blended([(4.3, 1.5, 4.55, 1.75)])  # no room inside even for the tightest arc
    assert r >= r_min
    assert abs(xy[1, 1] - 1.0) > 1e-3  # the arc begins off the first leg: the corner moved


def test_a_corner_between_short_segments_is_turned_in_place() -> None:
    """A zig-zag of 0.3 m segments leaves no room for even the tightest arc, so the robot
    stops and turns there; a gentle bend still blends (a wide arc)."""
    sg = shortcut_grid(_grid([]), 0.36)
    zig = np.array([[1.0, 1.0], [1.3, 1.0], [1.3, 1.3], [1.6, 1.3]])
    xy, kappa = blend(sg, zig, KIN)
    np.testing.assert_array_equal(xy, zig)
    assert not np.any(kappa)
    bend = np.array([[1.0, 1.0], [3.0, 1.0], [5.0, 1.01]])
    xy, kappa = blend(sg, bend, KIN)
    assert np.count_nonzero(kappa) == 1 and abs(kappa).max() < 1.0


def test_kinematics_limits_are_validated_by_name() -> None:
    """max_curvature and max_lateral_accel must be positive and finite; the error names them."""
    from pydantic import ValidationError

    for field in ("max_curvature", "max_lateral_accel"):
        for bad in (0.0, -1.0, math.inf):
            with pytest.raises(ValidationError, match=field):
                Kinematics.model_validate({field: bad})


def test_blend_keeps_the_shortcut_geometry_off_the_arcs() -> None:
    """Away from its corners a blended path lies on the shortcut polyline: the arcs only
    replace the vertices' neighbourhoods."""
    sg = shortcut_grid(_grid([]), 0.36)
    path = shortcut(sg, np.array([[1.0, 1.0], [6.0, 1.0], [6.0, 6.0], [1.5, 6.0]]))
    xy, kappa = blend(sg, path, KIN)
    for k in np.flatnonzero(kappa == 0.0)[1:]:
        a, b = xy[k - 1], xy[k]
        for p in (a, b):
            d = min(_seg_dist(p, path[i], path[i + 1]) for i in range(len(path) - 1))
            assert d < 1e-9


def _seg_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    u = min(max(float((p - a) @ ab) / float(ab @ ab), 0.0), 1.0)
    return float(np.hypot(*(p - a - u * ab)))
