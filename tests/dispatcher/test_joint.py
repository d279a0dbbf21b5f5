"""Joint plans for jammed robots: PBS on the roadmap, turned into timed plans (pure)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from dispatcher.joint import Mover, joint_plan
from planner.movingai import read_movingai
from planner.reservations import positions
from planner.roadmap import Roadmap, build_roadmap
from schemas.config import Footprint, Kinematics
from schemas.mapspec import RoadmapSpec
from tests.e2e.traffic import RES, write_grid_map

KIN = Kinematics()
FP = Footprint()
ROOMS = [(0.25, 2.25, 11.75, 3.25)]  # one lane, 11.5 m
POCKET = (5.75, 3.25, 6.75, 4.75)  # a bay beside the lane, one robot deep


def _roadmap(tmp_path: Path, free: list[tuple[float, float, float, float]]) -> Roadmap:
    path = write_grid_map(tmp_path / "lane.map", 12.0, 5.5, free)
    return build_roadmap(read_movingai(path, RES), FP, RoadmapSpec())


def _min_gap(plans: dict[str, list], kin: Kinematics, t0: float, t1: float) -> float:
    times = np.arange(t0, t1, 0.05)
    xy = [positions(p, times, kin)[:, :2] for p in plans.values()]
    return float(np.min(np.hypot(*(xy[0] - xy[1]).T)))


def test_head_on_in_a_lane_with_a_bay_one_robot_side_steps(tmp_path: Path) -> None:
    """Nose to nose in a one-lane aisle: neither can wait its way out and a retreat of
    either runs the whole lane. Jointly, one side-steps into the bay beside the lane and
    the other passes; both reach their goals and their centres stay apart."""
    rm = _roadmap(tmp_path, [*ROOMS, POCKET])
    r1 = Mover("r1", (5.25, 2.75, 0.0), (10.75, 2.75), KIN, FP.bounding_radius)
    r2 = Mover("r2", (7.25, 2.75, math.pi), (1.25, 2.75), KIN, FP.bounding_radius)
    jp = joint_plan(rm, [r1, r2], [], 100.0, 0.2, budget_s=5.0)
    assert jp is not None
    for m in (r1, r2):
        end = jp.paths[m.robot_id][-1]
        assert math.hypot(end.x - m.goal[0], end.y - m.goal[1]) < 1e-6
        assert end.t == jp.ends and jp.paths[m.robot_id][0].t == 100.0
    ys = [p.y for path in jp.paths.values() for p in path]
    assert max(ys) > 3.2  # somebody used the bay
    assert _min_gap(jp.paths, KIN, 100.0, jp.ends) >= 2 * FP.bounding_radius


def test_no_bay_no_joint_plan(tmp_path: Path) -> None:
    """The same lane without the bay: no joint plan exists within the area searched."""
    rm = _roadmap(tmp_path, ROOMS)
    r1 = Mover("r1", (5.25, 2.75, 0.0), (10.75, 2.75), KIN, FP.bounding_radius)
    r2 = Mover("r2", (7.25, 2.75, math.pi), (1.25, 2.75), KIN, FP.bounding_radius)
    assert joint_plan(rm, [r1, r2], [], 0.0, 0.2, budget_s=1.0) is None


def test_an_obstacle_robot_takes_its_nodes_out(tmp_path: Path) -> None:
    """A robot serving in the bay is not part of the plan: its nodes are not used, so the
    jam has no joint solution."""
    rm = _roadmap(tmp_path, [*ROOMS, POCKET])
    r1 = Mover("r1", (5.25, 2.75, 0.0), (10.75, 2.75), KIN, FP.bounding_radius)
    r2 = Mover("r2", (7.25, 2.75, math.pi), (1.25, 2.75), KIN, FP.bounding_radius)
    assert joint_plan(rm, [r1, r2], [(6.25, 4.25, FP.bounding_radius)], 0.0, 0.2,
                      budget_s=1.0) is None


def test_robots_jammed_closer_than_two_nodes_still_get_a_joint_plan(tmp_path: Path) -> None:
    """Stopped 0.8 m apart, nose to nose: their nearest nodes (0.5 m apart) conflict, so
    one starts from the next node out, which its first step drives to."""
    rm = _roadmap(tmp_path, [*ROOMS, POCKET])
    r1 = Mover("r1", (6.0, 2.75, 0.0), (10.75, 2.75), KIN, FP.bounding_radius)
    r2 = Mover("r2", (6.8, 2.75, math.pi), (1.25, 2.75), KIN, FP.bounding_radius)
    jp = joint_plan(rm, [r1, r2], [], 0.0, 0.2, budget_s=5.0)
    assert jp is not None
    assert _min_gap(jp.paths, KIN, 0.0, jp.ends) >= 0.75  # never closer than they began


def test_a_stretch_one_robot_drives_alone_is_one_run_not_a_stop_at_every_node() -> None:
    """r1 drives three nodes east while r2 waits, then both move: r1's three nodes take
    one rest-to-rest run (the time `time_path` gives 1.5 m), not three 0.5 m runs each
    ended by a lock-step hold; the step where both move stays a lock step."""
    from dispatcher.joint import STEP_MARGIN_S, _timed
    from planner.motion import time_path

    r1 = Mover("r1", (0.0, 0.0, 0.0), (2.0, 0.0), KIN, FP.bounding_radius)
    r2 = Mover("r2", (0.0, 3.0, 0.0), (0.5, 3.0), KIN, FP.bounding_radius)
    a = [np.asarray(p) for p in ((0.0, 0.0), (0.5, 0.0), (1.0, 0.0), (1.5, 0.0), (2.0, 0.0))]
    b = [np.asarray(p) for p in ((0.0, 3.0),) * 4 + ((0.5, 3.0),)]
    paths, ends = _timed([r1, r2], {"r1": a, "r2": b}, 10.0)
    one_run = time_path(np.asarray(a[:4]), 0.0, 10.0, KIN)[-1].t
    at_1_5 = next(p for p in paths["r1"] if abs(p.x - 1.5) < 1e-9)
    assert abs(at_1_5.t - one_run) < 1e-9
    last_step = time_path(np.asarray([a[3], a[4]]), 0.0, 0.0, KIN)[-1].t
    assert abs(ends - (one_run + STEP_MARGIN_S + last_step + STEP_MARGIN_S)) < 1e-9
    r2_leaves = [p.t for p in paths["r2"] if p.x == 0.0][-1]
    assert abs(r2_leaves - (one_run + STEP_MARGIN_S)) < 1e-9  # not before r1 is through
