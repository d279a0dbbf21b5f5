"""Baselines: collision-free paths by an independent check, typed failures, equal budgets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.baselines import (
    FootprintChecker,
    HybridAStarParams,
    NoPathError,
    RrtStarParams,
    StartBlockedError,
    astar_grid,
    decode,
    dubins_paths,
    edf_permutation,
    grid_frame,
    hybrid_astar,
    rrt_star,
    shortcut,
    solve_ga,
    solve_pso,
)
from planner.baselines.astar import octile
from planner.grid import OccupancyGrid
from planner.seq import MaxIterations, SeqInstance, check_solution, solve
from planner.seq.exact import solve_exact
from schemas.config import AcoConfig, Footprint

RES = 0.1
FP = Footprint()  # 0.6 m x 0.4 m rectangle, bounding radius 0.36 m


def _grid(walls: list[tuple[float, float, float, float]], size: float = 6.0) -> OccupancyGrid:
    n = int(round(size / RES))
    occ = np.zeros((n, n), dtype=bool)
    occ[:2, :] = occ[-2:, :] = occ[:, :2] = occ[:, -2:] = True  # 0.2 m outer walls
    for x0, y0, x1, y1 in walls:
        r0, r1, c0, c1 = (int(round(v / RES)) for v in (y0, y1, x0, x1))
        occ[r0:r1, c0:c1] = True
    return OccupancyGrid(occ, RES)


@pytest.fixture(scope="module")
def wall_map() -> OccupancyGrid:
    """6 m x 6 m, a wall from the floor up to y = 4 m at x = 2.9-3.1 m: go round the top."""
    return _grid([(2.9, 0.0, 3.1, 4.0)])


@pytest.fixture(scope="module")
def boxed_map() -> OccupancyGrid:
    """The goal region (4-6 m, 4-6 m corner) is sealed off by walls."""
    return _grid([(3.6, 3.6, 6.0, 3.8), (3.6, 3.6, 3.8, 6.0)])


def _occupied_squares(grid: OccupancyGrid) -> np.ndarray:
    rr, cc = np.nonzero(grid.occupied)
    return np.stack([cc * RES, rr * RES], axis=1)  # lower-left corners


def _densify(xy: np.ndarray, step: float = 0.01) -> np.ndarray:
    out = [xy[:1]]
    for a, b in zip(xy[:-1], xy[1:], strict=True):
        k = max(1, int(math.ceil(np.linalg.norm(b - a) / step)))
        t = np.linspace(0, 1, k + 1)[1:, None]
        out.append(a + t * (b - a))
    return np.vstack(out)


def _min_clearance(grid: OccupancyGrid, pts: np.ndarray) -> float:
    """Brute force: smallest distance from any point to any occupied cell square."""
    sq = _occupied_squares(grid)
    best = math.inf
    for chunk in np.array_split(pts, max(1, len(pts) // 200)):
        dx = np.maximum(np.maximum(sq[None, :, 0] - chunk[:, None, 0],
                                   chunk[:, None, 0] - (sq[None, :, 0] + RES)), 0.0)
        dy = np.maximum(np.maximum(sq[None, :, 1] - chunk[:, None, 1],
                                   chunk[:, None, 1] - (sq[None, :, 1] + RES)), 0.0)
        best = min(best, float(np.hypot(dx, dy).min()))
    return best


def _rectangle_hits(grid: OccupancyGrid, xy: np.ndarray, theta: np.ndarray) -> int:
    """Poses whose 0.6 x 0.4 m rectangle (sampled every 2 cm) covers an occupied cell."""
    lx, ly = np.meshgrid(np.linspace(-FP.length / 2, FP.length / 2, 31),
                         np.linspace(-FP.width / 2, FP.width / 2, 21))
    lx, ly = lx.ravel(), ly.ravel()
    hits = 0
    for (x, y), th in zip(xy, theta, strict=True):
        c, s = math.cos(th), math.sin(th)
        px, py = x + c * lx - s * ly, y + s * lx + c * ly
        r = np.floor(py / RES).astype(int)
        col = np.floor(px / RES).astype(int)
        inside = (r >= 0) & (col >= 0) & (r < grid.rows) & (col < grid.cols)
        if not inside.all() or grid.occupied[r, col].any():
            hits += 1
    return hits


START, GOAL = (1.0, 1.0), (5.0, 1.0)


def test_astar_path_is_collision_free_and_goes_round_the_wall(wall_map: OccupancyGrid) -> None:
    """A* on the inflated grid: every point of the path keeps the bounding radius."""
    frame = grid_frame(wall_map, FP.bounding_radius)
    res = astar_grid(frame, START, GOAL)
    assert np.allclose(res.xy[0], START) and np.allclose(res.xy[-1], GOAL)
    assert res.xy[:, 1].max() > 4.0  # it had to pass above the wall
    assert _min_clearance(wall_map, _densify(res.xy)) >= FP.bounding_radius


def test_astar_is_octile_optimal_without_obstacles() -> None:
    """On an empty room the A* length is the octile distance between the cell centres."""
    frame = grid_frame(_grid([]), FP.bounding_radius)
    a, b = (1.05, 1.05), (4.55, 2.35)
    res = astar_grid(frame, a, b)
    # The endpoints replace their cell centres, which can only shorten the path.
    assert res.length <= octile(23 - 10, 45 - 10) * RES + 1e-9
    assert res.length >= math.dist(a, b) - 1e-9


def test_rrt_star_and_shortcut_are_collision_free(wall_map: OccupancyGrid) -> None:
    """RRT* (fixed sample budget) and its shortcut variant keep the bounding radius."""
    frame = grid_frame(wall_map, FP.bounding_radius)
    res = rrt_star(frame, START, GOAL, np.random.default_rng(0), RrtStarParams(samples=1500))
    assert np.allclose(res.xy[0], START) and np.allclose(res.xy[-1], GOAL)
    assert _min_clearance(wall_map, _densify(res.xy)) >= FP.bounding_radius
    short = shortcut(frame, res.xy)
    assert np.linalg.norm(np.diff(short, axis=0), axis=1).sum() <= res.length + 1e-9
    assert _min_clearance(wall_map, _densify(short)) >= FP.bounding_radius


def test_hybrid_astar_footprint_never_touches_an_obstacle(wall_map: OccupancyGrid) -> None:
    """Hybrid A*: the rectangle at every pose (5 cm apart) covers no occupied cell, and the
    path respects the minimum turning radius."""
    prm = HybridAStarParams()
    res = hybrid_astar(wall_map, FP, (*START, 0.0), GOAL, prm)
    assert np.allclose(res.xy[0], START) and np.linalg.norm(res.xy[-1] - GOAL) < 1e-6
    assert len(res.theta) == len(res.xy)
    assert _rectangle_hits(wall_map, res.xy, res.theta) == 0
    seg = np.linalg.norm(np.diff(res.xy, axis=0), axis=1)
    dth = np.abs((np.diff(res.theta) + math.pi) % (2 * math.pi) - math.pi)
    moving = seg > 1e-6
    # heading change over chord length: the chord is a little shorter than the arc
    assert np.all(dth[moving] / seg[moving] <= 1.01 / prm.min_turn_radius)


def test_dubins_words_reach_the_goal_pose() -> None:
    """Every Dubins word ends exactly at the goal pose; a straight shot has the distance."""
    rng = np.random.default_rng(3)
    for _ in range(50):
        s = (*rng.uniform(-3, 3, 2), rng.uniform(-math.pi, math.pi))
        g = (*rng.uniform(-3, 3, 2), rng.uniform(-math.pi, math.pi))
        for d in dubins_paths(s, g, 0.7):
            e = d.sample(0.05)[-1]
            assert math.hypot(e[0] - g[0], e[1] - g[1]) < 1e-9
            assert abs((e[2] - g[2] + math.pi) % (2 * math.pi) - math.pi) < 1e-9
    assert dubins_paths((0, 0, 0), (3, 0, 0), 1.0)[0].length == pytest.approx(3.0)


@pytest.mark.parametrize("method", ["A*", "RRT*", "Hybrid A*"])
def test_unreachable_goal_is_a_typed_failure(boxed_map: OccupancyGrid, method: str) -> None:
    """A sealed-off goal raises NoPathError (never None or an empty path)."""
    frame = grid_frame(boxed_map, FP.bounding_radius)
    goal = (5.0, 5.0)
    with pytest.raises(NoPathError, match=r"A\*|RRT\*"):
        if method == "A*":
            astar_grid(frame, START, goal)
        elif method == "RRT*":
            rrt_star(frame, START, goal, np.random.default_rng(0), RrtStarParams(samples=300))
        else:
            hybrid_astar(boxed_map, FP, (*START, 0.0), goal, HybridAStarParams(max_expansions=800))


def test_goal_inside_an_obstacle_is_start_blocked(wall_map: OccupancyGrid) -> None:
    frame = grid_frame(wall_map, FP.bounding_radius)
    with pytest.raises(StartBlockedError, match="goal"):
        astar_grid(frame, START, (3.0, 2.0))
    with pytest.raises(StartBlockedError, match="goal"):
        hybrid_astar(wall_map, FP, (*START, 0.0), (3.0, 2.0),
                     checker=FootprintChecker(wall_map, FP, 0.05))


def _instance(n: int, seed: int) -> SeqInstance:
    """One vehicle at node 0, n tasks on a 10 m square, windows of mixed tightness."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, 10, (n + 1, 2))
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    e = np.r_[0.0, rng.uniform(0, 20, n)]
    latest = np.r_[np.inf, e[1:] + rng.uniform(3, 25, n)]
    return SeqInstance(travel=d, cost=d, earliest=e, latest=latest, service=np.zeros(n + 1),
                       starts=np.array([0]), ready=np.array([0.0]), ends=np.array([-1]),
                       tasks=np.arange(1, n + 1), makespan_weight=0.1)


def test_ga_pso_and_aco_get_the_same_evaluation_budget() -> None:
    """ACO evaluates 1 + ants x iterations full solutions; GA and PSO are held to that count,
    return feasible routes, and none beats the exact optimum."""
    inst = _instance(9, 1)
    ants, iters = 10, 15
    seen: list[int] = []
    aco = solve(inst, MaxIterations(iters), 0, AcoConfig(n_ants=ants),
                on_iteration=lambda info: seen.append(info.iteration))
    assert seen == list(range(1, iters + 1)) and aco.iterations == iters
    budget = 1 + ants * iters
    opt = solve_exact(inst)
    for solver in (solve_ga, solve_pso):
        res = solver(inst, budget, np.random.default_rng(0))
        assert res.evaluations == budget
        assert res.history[-1].evaluations == budget
        ok, cost, served = check_solution(inst, res.routes)
        assert ok and served == -res.key[0] and cost == pytest.approx(res.key[1])
        assert (-served, cost) >= (-opt.served, opt.cost - 1e-9)
    assert (-aco.best.served, aco.best.cost) >= (-opt.served, opt.cost - 1e-9)


def test_same_seed_same_order() -> None:
    inst = _instance(7, 2)
    a = solve_ga(inst, 200, np.random.default_rng(5))
    b = solve_ga(inst, 200, np.random.default_rng(5))
    assert a.routes == b.routes and a.key == b.key
    c = solve_pso(inst, 200, np.random.default_rng(5))
    d = solve_pso(inst, 200, np.random.default_rng(5))
    assert c.routes == d.routes


def test_edf_order_and_decoder_skip_late_tasks() -> None:
    """EDF sorts by deadline; the decoder leaves out a task it can no longer reach in time."""
    inst = _instance(8, 4)
    perm = edf_permutation(inst)
    assert list(inst.latest[perm]) == sorted(inst.latest[perm])
    routes = decode(inst, perm)
    ok, _, served = check_solution(inst, routes)
    assert ok and served == len(routes[0])


def test_wilcoxon_signed_rank_exact_and_normal() -> None:
    """The benchmark's paired test: exact tail for small n, symmetric data gives p = 1."""
    from antfleet.paperbench.stats import wilcoxon_signed_rank

    assert wilcoxon_signed_rank([1, 2, 3, 4, 5], [0, 0, 0, 0, 0]) == pytest.approx(2 / 32)
    assert wilcoxon_signed_rank([1, -1, 2, -2], [0, 0, 0, 0]) == pytest.approx(1.0)
    assert wilcoxon_signed_rank([3, 3, 3], [3, 3, 3]) == 1.0
    rng = np.random.default_rng(0)
    x = rng.normal(size=80)
    assert wilcoxon_signed_rank(x + 1.0, x) < 1e-6  # normal approximation branch


def test_hybrid_drive_time_matches_the_motion_model_on_a_straight_line() -> None:
    """No curvature: the Hybrid A* speed profile is the rest-to-rest trapezoid; an arc is
    slower than its length at full speed (yaw-rate limit)."""
    from planner.baselines.hybrid_astar import drive_time
    from planner.motion import run_time
    from schemas.config import Kinematics

    kin = Kinematics()
    xy = np.stack([np.linspace(0, 6, 121), np.zeros(121)], axis=1)
    assert drive_time(xy, np.zeros(121), kin) == pytest.approx(run_time(6.0, kin), rel=1e-6)
    a = np.linspace(0, math.pi, 101)
    arc = np.stack([0.5 * np.sin(a), 0.5 * (1 - np.cos(a))], axis=1)
    assert drive_time(arc, a, kin) >= math.pi * 0.5 / (kin.rotation_rate * 0.5)
