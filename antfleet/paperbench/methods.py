"""Every method of Tables I-II on one scenario: the roadmap planners on the same
SeqInstance, the grid path planners in EDF order, and the exact optimum."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from antfleet.paperbench.scenarios import (
    FOOTPRINT,
    N_ANTS,
    TURN_THRESHOLD,
    Context,
    MethodRun,
    Scenario,
)
from planner import api
from planner.baselines import (
    NoPathError,
    astar_grid,
    edf_routes,
    hybrid_astar,
    rrt_star,
    shortcut,
    solve_ga,
    solve_pso,
)
from planner.baselines.ga import OrderResult
from planner.baselines.hybrid_astar import drive_time, move_curvature
from planner.legs import clear_cache
from planner.metrics import TaskOutcome, fleet_metrics
from planner.motion import run_time, time_path
from planner.objective import Normalisers, objective_F
from planner.problem import PlanningProblem, TaskRequest
from planner.seq import MaxIterations, SeqInstance
from planner.seq.exact import solve_exact
from schemas.config import AcoConfig

# ---------------------------------------------------------------- roadmap methods


@dataclass
class Prepared:
    """planner.api.prepare's output (leg tables, set-aside tasks, normalisers, instance),
    and the wall time it took from a cold leg cache."""

    api: api.Prepared
    seconds: float

    @property
    def inst(self) -> SeqInstance | None:
        return self.api.instance

    @property
    def norm(self) -> Normalisers:
        return self.api.normalisers


def prepare(problem: PlanningProblem) -> Prepared:
    clear_cache(problem.roadmap)  # time the leg searches from scratch
    t0 = time.perf_counter()
    prep = api.prepare(problem)
    return Prepared(prep, time.perf_counter() - t0)


def assemble(
    problem: PlanningProblem, prep: Prepared, routes: Sequence[Sequence[int]]
) -> api.PlanResult:
    m = prep.api.tables.m
    idx = (
        api.routes_from_solution(prep.api, routes)
        if prep.inst is not None
        else [[] for _ in range(m)]
    )
    return api.result_from_routes(problem, prep.api, idx)


def _from_plan(
    method: str, sc: Scenario, res: api.PlanResult, seconds: float, evaluations: int = 0
) -> MethodRun:
    reached = {t.task_id: t for route in res.routes.values() for t in route.tasks}
    outcomes = []
    for t in sc.problem.tasks:
        rt = reached.get(t.task_id)
        outcomes.append(
            TaskOutcome(
                t.task_id, t.earliest, t.latest, rt.arrival if rt else None, rt.end if rt else None
            )
        )
    paths = [res.routes[r.robot_id].xy for r in sc.problem.robots]
    return _run(method, sc, paths, outcomes, seconds, res.normalisers, evaluations)


def _run(
    method: str,
    sc: Scenario,
    paths: list[np.ndarray],
    outcomes: Sequence[TaskOutcome],
    seconds: float,
    norm: Normalisers,
    evaluations: int = 0,
    failure: str = "",
) -> MethodRun:
    fm = fleet_metrics(paths, outcomes, TURN_THRESHOLD, start=0.0)
    return MethodRun(
        method,
        sc.index,
        sc.n_tasks,
        fm.length,
        seconds,
        fm.mean_turn_rad,
        fm.turning_rad,
        fm.curvature_std,
        fm.completion_pct,
        fm.makespan,
        objective_F(fm, sc.problem.weights, norm),
        fm.on_time,
        evaluations,
        failure,
        [np.asarray(p, dtype=float) for p in paths],
        tuple(outcomes),
    )


def aco_evaluations(iterations: int, n_ants: int = N_ANTS) -> int:
    """Full solutions the ACO evaluates: its greedy start ant plus n_ants per iteration.

    (The local search on each iteration's best ant evaluates moves, not full
    solutions, and is not counted; see benchmarks/README.md.)
    """
    return 1 + n_ants * iterations


def run_aco(
    sc: Scenario,
    prep: Prepared,
    iterations: int,
    seed: int,
    on_iteration: Callable[[Any], None] | None = None,
) -> tuple[MethodRun, api.PlanResult]:
    params = AcoConfig(n_ants=N_ANTS, max_iterations=max(iterations, 1))
    t0 = time.perf_counter()
    res = api.plan(sc.problem, MaxIterations(iterations), seed, params, on_iteration=on_iteration)
    secs = prep.seconds + (time.perf_counter() - t0)
    return _from_plan("ACO", sc, res, secs, aco_evaluations(res.iterations)), res


def run_order(
    method: str, sc: Scenario, prep: Prepared, budget: int, seed: int
) -> tuple[MethodRun, OrderResult | None]:
    t0 = time.perf_counter()
    out: OrderResult | None = None
    if prep.inst is None:
        routes: Sequence[Sequence[int]] = [[]]
    elif method == "GA":
        out = solve_ga(prep.inst, budget, np.random.default_rng([seed, 1]))
        routes = out.routes
    elif method == "PSO":
        out = solve_pso(prep.inst, budget, np.random.default_rng([seed, 2]))
        routes = out.routes
    elif method == "EDF (roadmap)":
        routes = edf_routes(prep.inst)
    elif method == "optimal":
        routes = solve_exact(prep.inst).routes
    else:
        raise ValueError(f"run_order: unknown method {method!r}")
    res = assemble(sc.problem, prep, routes)
    secs = prep.seconds + (time.perf_counter() - t0)
    return _from_plan(method, sc, res, secs, out.evaluations if out else 0), out


# ---------------------------------------------------------------- grid path planners


@dataclass
class _Robot:
    """A path planner's view of one robot while it works through the EDF list."""

    x: float
    y: float
    theta: float
    now: float
    kept: list[tuple[TaskRequest, np.ndarray]] = field(default_factory=list)
    bends: list[np.ndarray] = field(default_factory=list)  # Hybrid A*: each kept leg's curvature


def run_path_planner(
    method: str, sc: Scenario, ctx: Context, seed: int, norm: Normalisers,
    lateral: bool = False,
) -> list[MethodRun]:
    """A*, Hybrid A* or RRT* (the last also yields RRT*+shortcut) over the EDF order.

    Tasks are taken by deadline. For each, the robots (one, unless --robots) plan
    from where they stand, cheapest lower bound first, and the task goes to the robot
    whose planned path arrives earliest inside the window; with no such robot it is
    skipped. Paths are timed with the shared motion model (rest-to-rest runs, turns
    in place); Hybrid A* drives its curvature-continuous path without stopping, at
    the speed its yaw-rate limit allows on each arc (`drive_time`; `lateral`: and the
    lateral-acceleration limit, as blended roadmap legs). The shortcut
    variant smooths the legs RRT* kept and times them on its own clock. Hybrid A*'s
    run keeps its paths' curvature (`MethodRun.curvatures`).
    """
    rng = np.random.default_rng([seed, 3])
    t0 = time.perf_counter()
    fleet = [_Robot(r.x, r.y, r.theta, r.ready_at) for r in sc.problem.robots]
    kins = [r.kinematics for r in sc.problem.robots]
    outcomes: dict[str, TaskOutcome] = {}
    failures: list[str] = []
    for k in _edf_task_order(sc):
        task = sc.problem.tasks[int(k)]
        goal = sc.points[int(k)]
        # No path is shorter than the straight line and no run of it faster than the
        # rest-to-rest trapezoid: robots this bound already makes late are not planned.
        bounds = sorted(
            (rb.now + run_time(math.hypot(goal[0] - rb.x, goal[1] - rb.y), kins[i]), i)
            for i, rb in enumerate(fleet)
        )
        best: tuple[float, int, np.ndarray, float, np.ndarray] | None = None
        for lb, i in bounds:
            if lb > task.latest + 1e-6 or (best is not None and lb >= best[0]):
                break
            rb, kin = fleet[i], kins[i]
            try:
                if method == "A*":
                    res = astar_grid(ctx.frame, (rb.x, rb.y), goal)
                elif method == "RRT*":
                    res = rrt_star(ctx.frame, (rb.x, rb.y), goal, rng)
                elif method == "Hybrid A*":
                    res = hybrid_astar(
                        ctx.grid, FOOTPRINT, (rb.x, rb.y, rb.theta), goal, checker=ctx.checker
                    )
                else:
                    raise ValueError(f"run_path_planner: unknown method {method!r}")
            except NoPathError as exc:
                failures.append(f"{task.task_id}/{sc.problem.robots[i].robot_id}: {exc}")
                continue
            bend = np.zeros(len(res.xy))
            if method == "Hybrid A*":
                arrive = rb.now + drive_time(res.xy, res.theta, kin, lateral)
                end_theta = res.end_heading if res.end_heading is not None else rb.theta
                bend = move_curvature(res.xy, res.theta)
            else:
                tp = time_path(res.xy, rb.theta, rb.now, kin)
                arrive, end_theta = tp[-1].t, tp[-1].theta
            if arrive <= task.latest + 1e-6 and (best is None or arrive < best[0]):
                best = (arrive, i, res.xy, end_theta, bend)
        if best is None:
            continue
        arrive, i, xy, end_theta, bend = best
        rb = fleet[i]
        done = max(arrive, task.earliest) + task.service_time
        outcomes[task.task_id] = TaskOutcome(task.task_id, task.earliest, task.latest, arrive, done)
        rb.kept.append((task, xy))
        rb.bends.append(bend)
        rb.now, rb.theta, rb.x, rb.y = done, end_theta, float(xy[-1, 0]), float(xy[-1, 1])
    secs = time.perf_counter() - t0
    robots = sc.problem.robots
    paths = [
        np.vstack([np.array([[r.x, r.y]])] + [xy[1:] for _, xy in rb.kept])
        for r, rb in zip(robots, fleet, strict=True)
    ]
    runs = [
        _run(method, sc, paths, _outcomes(sc, outcomes), secs, norm, failure="; ".join(failures))
    ]
    if method == "Hybrid A*":
        runs[0].curvatures = [np.concatenate([[0.0]] + [b[1:] for b in rb.bends])
                              for rb in fleet]
    if method == "RRT*":
        ts = time.perf_counter()
        smooth = [[(task, shortcut(ctx.frame, xy)) for task, xy in rb.kept] for rb in fleet]
        secs_sc = secs + time.perf_counter() - ts
        got: dict[str, TaskOutcome] = {}
        for r, legs in zip(robots, smooth, strict=True):
            theta, now = r.theta, r.ready_at
            for task, xy in legs:
                tp = time_path(xy, theta, now, r.kinematics)
                arrive, theta = tp[-1].t, tp[-1].theta
                now = max(arrive, task.earliest) + task.service_time
                got[task.task_id] = TaskOutcome(
                    task.task_id, task.earliest, task.latest, arrive, now
                )
        spaths = [
            np.vstack([np.array([[r.x, r.y]])] + [xy[1:] for _, xy in legs])
            for r, legs in zip(robots, smooth, strict=True)
        ]
        runs.append(
            _run(
                "RRT*+shortcut",
                sc,
                spaths,
                _outcomes(sc, got),
                secs_sc,
                norm,
                failure="; ".join(failures),
            )
        )
    return runs


def _edf_task_order(sc: Scenario) -> np.ndarray:
    tasks = sc.problem.tasks
    latest = np.array([t.latest for t in tasks])
    earliest = np.array([t.earliest for t in tasks])
    return np.lexsort((np.arange(len(tasks)), earliest, latest))


def _outcomes(sc: Scenario, got: dict[str, TaskOutcome]) -> list[TaskOutcome]:
    return [
        got.get(t.task_id, TaskOutcome(t.task_id, t.earliest, t.latest, None, None))
        for t in sc.problem.tasks
    ]


# ---------------------------------------------------------------- the benchmark


def run_scenario(
    ctx: Context, sc: Scenario, seed: int, iterations: int, exact_max: int
) -> list[MethodRun]:
    prep = prepare(sc.problem)
    runs: list[MethodRun] = []
    runs += run_path_planner("A*", sc, ctx, seed, prep.norm)
    budget = aco_evaluations(iterations)
    runs.append(run_order("GA", sc, prep, budget, seed)[0])
    runs.append(run_order("PSO", sc, prep, budget, seed)[0])
    runs += run_path_planner("RRT*", sc, ctx, seed, prep.norm)
    runs += run_path_planner("Hybrid A*", sc, ctx, seed, prep.norm)
    runs.append(run_order("EDF (roadmap)", sc, prep, budget, seed)[0])
    runs.append(run_aco(sc, prep, iterations, seed)[0])
    # The instance holds only the tasks some robot can reach inside their window (the
    # rest are unserved for every method), so the exact DP's size is that count.
    if prep.inst is None or prep.inst.n_tasks <= exact_max:
        runs.append(run_order("optimal", sc, prep, budget, seed)[0])
    return runs
