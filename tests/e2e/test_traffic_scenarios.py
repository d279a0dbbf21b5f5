"""Traffic that must not lock up, end to end (issue 16): real agents, checked from the MCAP.

Each robot starts in another's way and parks elsewhere, so the fleet must untangle
itself: prioritised plans with holds where they suffice, an idle robot moved aside
when a mover is due where it stands, a joint plan shortly before two robots would
meet in a conflict the holds cannot solve, and the run-time deadlock recovery (a
wait-for cycle or a robot stuck too long gets a joint plan, or one robot backs off,
rear first when it has no room to turn) where they do not.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from schemas.config import FleetConfig, RobotConfig
from schemas.mapspec import RoadmapSpec, WarehouseMapSpec
from schemas.orders import Order, OrderState
from schemas.robot import Plan
from tests.e2e.traffic import (
    pose,
    recorded_states,
    scenario_config,
    separation,
    wait_parked,
    write_grid_map,
)
from tests.procs import write_fast_fleet
from tests.reliability.harness import FLEET, fleet, order

SPEED = 4.0
MIN_CENTRES_M = 0.25  # issue 20: every pair of robots this far apart, centre to centre
BUDGET_FLEET_S = 240.0  # a few deadlock rounds (detection, joint plan or back-off) and drives


def _run(tmp_path: Path, cfg: FleetConfig, orders: Sequence[Order] = (),
         budget: float = BUDGET_FLEET_S) -> list[Plan]:
    """Run the fleet until every order is final and every robot parked; check the MCAP.
    Returns the plans the fleet was sent."""
    run = tmp_path / "run.mcap"
    with fleet(tmp_path, len(cfg.robots), cfg.speed, config=cfg, record=run) as f:
        for o in orders:
            f.client.submit(o)
        took = wait_parked(f, cfg, budget, [o.order_id for o in orders])
        print(f"all parked after {took:.1f} fleet s")
        for o in orders:
            last = f.watch.last(o.order_id)
            assert last is not None and last.state == OrderState.COMPLETED, last
        with f.watch.lock:
            plans = [p for _, p in f.watch.plans]
    sep = separation(run, cfg)
    print(f"{sep.checks} pairwise checks, closest centres {sep.closest_m:.2f} m")
    assert sep.overlaps == (), sep.overlaps[:5]
    assert sep.checks > 100
    assert sep.closest_m >= MIN_CENTRES_M
    return plans


def _any_angle_runs(plans: Sequence[Plan]) -> int:
    """Segments of the plans, past each plan's first, off the lattice's 45-degree headings."""
    n = 0
    for p in plans:
        for a, b in zip(p.waypoints[1:], p.waypoints[2:], strict=False):
            if math.hypot(b.x - a.x, b.y - a.y) < 1e-3:
                continue
            h = math.atan2(b.y - a.y, b.x - a.x) / (math.pi / 4)
            n += abs(h - round(h)) > 1e-6
    return n


def test_head_on_swap_in_a_one_lane_aisle(tmp_path: Path) -> None:
    """Two rooms joined by an aisle one robot wide. r1 and r2 stand nose to nose in it,
    each parked in the room behind the other: waiting cannot solve it, one must back out
    of the aisle into its room and let the other by."""
    m = write_grid_map(tmp_path / "aisle.map", 16.0, 5.5,
                       [(0.25, 0.25, 4.25, 5.25), (11.75, 0.25, 15.75, 5.25),
                        (4.25, 2.25, 11.75, 3.25)])
    cfg = scenario_config(m, [
        RobotConfig(robot_id="r1", start=pose(7.25, 2.75), park=pose(14.25, 2.75)),
        RobotConfig(robot_id="r2", start=pose(8.75, 2.75, math.pi), park=pose(1.75, 2.75)),
    ], SPEED)
    _run(tmp_path, cfg)


def test_four_robots_enter_a_crossing_at_once(tmp_path: Path) -> None:
    """A plus of 3 m wide aisles; one robot at the end of each arm, parked at the end of
    the opposite one: all four reach the centre together, two pairs head-on."""
    m = write_grid_map(tmp_path / "plus.map", 15.0, 15.0,
                       [(0.25, 5.75, 14.75, 8.75), (5.75, 0.25, 8.75, 14.75)])
    c = 7.25
    ends = {"n": (c, 13.25, -math.pi / 2), "s": (c, 1.25, math.pi / 2),
            "e": (13.25, c, math.pi), "w": (1.25, c, 0.0)}
    opposite = {"n": "s", "s": "n", "e": "w", "w": "e"}
    cfg = scenario_config(m, [
        RobotConfig(robot_id=f"r{i + 1}", start=pose(*ends[k]),
                    park=pose(*ends[opposite[k]][:2]))
        for i, k in enumerate(("n", "e", "s", "w"))], SPEED)
    _run(tmp_path, cfg)


def test_a_robot_parked_on_the_only_route_moves_aside(tmp_path: Path) -> None:
    """r2 parks in the middle of the only corridor between two rooms; r1 must get through
    it to its park in the far room. r2 has nothing to do and stands still, so waiting
    never ends: it is moved aside into the far room, then goes back to its park."""
    m = write_grid_map(tmp_path / "corridor.map", 16.0, 5.5,
                       [(0.25, 0.25, 4.25, 5.25), (11.75, 0.25, 15.75, 5.25),
                        (4.25, 2.25, 11.75, 3.25)])
    cfg = scenario_config(m, [
        RobotConfig(robot_id="r1", start=pose(1.75, 2.75), park=pose(14.25, 2.75)),
        RobotConfig(robot_id="r2", start=pose(8.25, 2.75)),
    ], SPEED)
    _run(tmp_path, cfg)


def test_eight_robots_on_the_paper_map_cross_over(tmp_path: Path) -> None:
    """The paper's warehouse with eight robots at its docks, each parked at the dock
    mirrored across the row, and an order per robot at the stations: every robot crosses
    the others' way, out and back."""
    base = FleetConfig.model_validate_json(write_fast_fleet(tmp_path, FLEET, 8, 8.0)
                                           .read_text())
    robots = [r.model_copy(update={"park": f"dock{8 - i}"}) for i, r in enumerate(base.robots)]
    cfg = base.model_copy(update={"robots": robots, "map": WarehouseMapSpec(docks=8)})
    stations = ["s01", "s04", "s07", "s10", "s02", "s05", "s08", "s11"]
    budget = 3 * BUDGET_FLEET_S  # 226 fleet s at x4 on an idle machine
    _run(tmp_path, cfg, [order(f"o{i + 1}", s, latest=budget) for i, s in enumerate(stations)],
         budget)


def test_four_robots_serve_the_paper_map_with_shortcut_legs(tmp_path: Path) -> None:
    """`[roadmap] smoothing = "shortcut"`: four robots at the docks serve a station each
    across the paper's warehouse and park at the mirrored dock. The dispatcher's plans
    carry any-angle runs, and the agents drive them: every order completed, no overlap,
    every pair of centres at least 0.25 m apart in the MCAP. (The lattice's "none" is
    what every other scenario here drives.)"""
    base = FleetConfig.model_validate_json(write_fast_fleet(tmp_path, FLEET, 4, 8.0)
                                           .read_text())
    robots = [r.model_copy(update={"park": f"dock{4 - i}"}) for i, r in enumerate(base.robots)]
    spec = RoadmapSpec.model_validate({"smoothing": "shortcut"})
    cfg = base.model_copy(update={"robots": robots, "roadmap": spec})
    stations = ["s16", "s07", "s10", "s01"]
    plans = _run(tmp_path, cfg, [order(f"o{i + 1}", s, latest=BUDGET_FLEET_S)
                                 for i, s in enumerate(stations)])
    cut = _any_angle_runs(plans)
    print(f"{len(plans)} plans, {cut} any-angle runs")
    assert cut > 0


def _turning_while_moving(run: Path) -> int:
    """Recorded states in which a robot drives and turns at once (a curve, not a stop and
    a turn in place): speed over 0.1 m/s and heading changing by over 0.2 rad/s."""
    n = 0
    for states in recorded_states(run).values():
        for a, b in zip(states, states[1:], strict=False):
            dt = b.stamp - a.stamp
            if dt <= 0:
                continue
            rate = abs(math.remainder(b.pose.theta - a.pose.theta, 2 * math.pi)) / dt
            n += min(a.speed, b.speed) > 0.1 and rate > 0.2
    return n


def test_two_robots_cross_on_blended_curves(tmp_path: Path) -> None:
    """`[roadmap] smoothing = "blend"`: a square room round a pillar, two robots in the
    bottom corners each parked in the opposite top corner. Each goes round the pillar's
    near corner on an arc and their straight runs after it cross: the plans carry the
    arcs, the agents drive them turning while they move, and the recorded run has no
    overlap, every pair of centres at least 0.25 m apart."""
    m = write_grid_map(tmp_path / "pillar.map", 9.0, 9.0,
                       [(0.25, 0.25, 8.75, 3.75), (0.25, 5.25, 8.75, 8.75),
                        (0.25, 0.25, 3.75, 8.75), (5.25, 0.25, 8.75, 8.75)])
    cfg = scenario_config(m, [
        RobotConfig(robot_id="r1", start=pose(1.25, 1.25), park=pose(7.75, 7.75)),
        RobotConfig(robot_id="r2", start=pose(7.75, 1.25, math.pi), park=pose(1.25, 7.75)),
    ], SPEED).model_copy(update={"roadmap": RoadmapSpec.model_validate({"smoothing": "blend"})})
    plans = _run(tmp_path, cfg)
    bent = sum(w.curvature != 0.0 for p in plans for w in p.waypoints)
    turning = _turning_while_moving(tmp_path / "run.mcap")
    print(f"{len(plans)} plans, {bent} waypoints on arcs, {turning} states turning while moving")
    assert bent > 0 and turning > 0
