"""The paper's experiment (sec. III, Tables I-II, Figs. 1-2), reproduced with our planners.

Setup (paper sec. III, with what the paper leaves open fixed here and stated):
- map: `generate_warehouse(WarehouseMapSpec())`, 20 m x 20 m at 0.1 m, static shelves;
  the lattice roadmap of planner.roadmap (0.5 m) for ACO/GA/PSO.
- one robot (the paper's Fig. 1 shows one vehicle) at dock1, heading +y, with the
  default kinematics: 1.0 m/s, 1.0 m/s^2 acceleration and deceleration, rotation in
  place at pi/2 rad/s; footprint 0.6 m x 0.4 m (bounding radius 0.36 m).
  `--robots N` puts N robots at dock1..dockN (the paper does not say how many).
- per run, n tasks with n uniform in --tasks (5-20), at distinct shelf stations
  (16 on this map; beyond 16 stations repeat), service time 0 s. Each window is
  [min(a, b), max(a, b)] of two independent uniform draws a, b in [5 s, 30 s],
  redrawn while narrower than 1 s. Times are from the plan start (t = 0).
- every method gets the same seeded scenarios; run i uses seed (S, i).

Methods: ACO (planner.plan), GA and PSO (planner.baselines) on the same SeqInstance
(same F, same count of evaluated solutions: 1 + ants x iterations), A*, Hybrid A*,
RRT* and RRT* with shortcut smoothing on the occupancy grid visiting tasks in
earliest-deadline-first order (a task is skipped when the planned path reaches it
after its window closes), EDF on the roadmap (the ACO's paths with the EDF order,
separating the effect of the order from that of the graph), and the exact optimum
of the sequencing instance where it has at most EXACT_MAX tasks (the tasks that
can be reached inside their windows at all).

All metrics come from planner.metrics on the final paths. Planning time is wall
time on a shared machine (noisy): for the roadmap methods it includes building the
turn-aware leg tables (paid once per scenario and charged to each of them).
"""

from __future__ import annotations

import csv
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from planner import api
from planner.baselines import (
    FootprintChecker,
    GridFrame,
    NoPathError,
    astar_grid,
    edf_routes,
    grid_frame,
    hybrid_astar,
    rrt_star,
    shortcut,
    solve_ga,
    solve_pso,
)
from planner.baselines.ga import OrderResult
from planner.baselines.hybrid_astar import drive_time
from planner.grid import OccupancyGrid
from planner.legs import clear_cache
from planner.mapgen import generate_warehouse
from planner.metrics import TaskOutcome, fleet_metrics
from planner.motion import run_time, time_path
from planner.objective import Normalisers, objective_F
from planner.problem import PlanningProblem, RobotStart, TaskRequest
from planner.roadmap import Roadmap, build_roadmap
from planner.seq import MaxIterations, SeqInstance
from planner.seq.exact import MAX_EXACT_TASKS, solve_exact
from schemas.config import AcoConfig, Footprint, Kinematics, ObjectiveWeights
from schemas.mapspec import WarehouseMapSpec

WINDOW = (5.0, 30.0)  # s, the paper's range
MIN_WIDTH = 1.0  # s
SERVICE = 0.0  # s
TURN_THRESHOLD = math.pi / 8  # f3 threshold (PlannerConfig default)
KIN = Kinematics()
FOOTPRINT = Footprint()
N_ANTS = 20
TABLE_ITERATIONS = 200  # ACO iterations per table run (GA/PSO: the same evaluations)
FIG2_ITERATIONS = 1000  # the paper's Fig. 2
EXACT_MAX = min(14, MAX_EXACT_TASKS)  # instance tasks (reachable in their window) for the DP
EXACT_MAX_FLEET = 9  # the same with several robots

METHODS = [
    "A*",
    "GA",
    "PSO",
    "RRT*",
    "RRT*+shortcut",
    "Hybrid A*",
    "EDF (roadmap)",
    "ACO",
    "optimal",
]
PAPER_TABLE1 = {  # Length (m), Time (s), Turning (rad), Smoothness (rad)
    "A*": (1349, 0.12, 0.4014, 0.2269),
    "GA": (1455, 3.78, 0.3665, 0.2967),
    "PSO": (1734, 2.37, 0.5934, 0.1571),
    "RRT*": (1627, 4.61, 0.4887, 0.2094),
    "Hybrid A*": (1264, 0.75, 0.3316, 0.192),
    "ACO": (1201, 0.64, 0.2793, 0.1222),
}
PAPER_TABLE2 = {"PSO": (75, 3.37), "GA": (73, 4.61), "ACO": (91, 3.64)}


@dataclass(frozen=True)
class Scenario:
    index: int
    n_tasks: int
    problem: PlanningProblem
    points: tuple[tuple[float, float], ...]  # task points (the stations' roadmap nodes)


@dataclass
class MethodRun:
    """One method on one scenario: the paper's metrics on its final path."""

    method: str
    scenario: int
    n_tasks: int
    length: float
    seconds: float
    mean_turn: float
    total_turn: float
    smoothness: float
    completion: float
    makespan: float
    objective: float
    served: int
    evaluations: int = 0
    failure: str = ""
    paths: list[np.ndarray] = field(default_factory=list)  # one polyline per robot
    outcomes: tuple[TaskOutcome, ...] = ()


@dataclass
class Context:
    """What every method shares: map, roadmap, grid views."""

    grid: OccupancyGrid
    roadmap: Roadmap
    frame: GridFrame
    checker: FootprintChecker


def make_context() -> Context:
    grid = generate_warehouse(WarehouseMapSpec())
    roadmap = build_roadmap(grid, FOOTPRINT)
    frame = grid_frame(grid, FOOTPRINT.bounding_radius)
    return Context(grid, roadmap, frame, FootprintChecker(grid, FOOTPRINT, 0.05))


def draw_window(rng: np.random.Generator) -> tuple[float, float]:
    while True:
        a, b = sorted(rng.uniform(WINDOW[0], WINDOW[1], 2))
        if b - a >= MIN_WIDTH:
            return float(a), float(b)


def make_scenario(
    ctx: Context,
    index: int,
    seed: int,
    tasks: tuple[int, int],
    kin: Kinematics = KIN,
    robots: int = 1,
) -> Scenario:
    rng = np.random.default_rng([seed, index])
    n = int(rng.integers(tasks[0], tasks[1] + 1))
    shelf = sorted(s for s in ctx.roadmap.stations if not s.startswith("dock"))
    picks = list(rng.permutation(shelf))
    while len(picks) < n:
        picks.append(str(rng.choice(shelf)))
    reqs = []
    for k in range(n):
        a, b = draw_window(rng)
        reqs.append(TaskRequest(f"t{k + 1:02d}", "paper", str(picks[k]), a, b, SERVICE))
    docks = sorted(
        (s for s in ctx.roadmap.stations if s.startswith("dock")), key=lambda s: int(s[4:])
    )
    if not 1 <= robots <= len(docks):
        raise ValueError(f"robots: expected 1..{len(docks)} (one per dock), got {robots}")
    starts = []
    for r in range(robots):
        dock = ctx.roadmap.positions[ctx.roadmap.stations[docks[r]]]
        starts.append(
            RobotStart(
                f"r{r + 1}", float(dock[0]), float(dock[1]), math.pi / 2, 0.0, kin, FOOTPRINT
            )
        )
    problem = PlanningProblem(
        ctx.roadmap, tuple(starts), tuple(reqs), ObjectiveWeights(), TURN_THRESHOLD
    )
    pts = tuple(
        tuple(float(v) for v in ctx.roadmap.positions[ctx.roadmap.stations[t.station]])
        for t in reqs
    )
    return Scenario(index, n, problem, pts)  # type: ignore[arg-type]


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


def run_path_planner(
    method: str, sc: Scenario, ctx: Context, seed: int, norm: Normalisers
) -> list[MethodRun]:
    """A*, Hybrid A* or RRT* (the last also yields RRT*+shortcut) over the EDF order.

    Tasks are taken by deadline. For each, the robots (one, unless --robots) plan
    from where they stand, cheapest lower bound first, and the task goes to the robot
    whose planned path arrives earliest inside the window; with no such robot it is
    skipped. Paths are timed with the shared motion model (rest-to-rest runs, turns
    in place); Hybrid A* drives its curvature-continuous path without stopping, at
    the speed its yaw-rate limit allows on each arc (`drive_time`). The shortcut
    variant smooths the legs RRT* kept and times them on its own clock.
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
        best: tuple[float, int, np.ndarray, float] | None = None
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
            if method == "Hybrid A*":
                arrive = rb.now + drive_time(res.xy, res.theta, kin)
                end_theta = res.end_heading if res.end_heading is not None else rb.theta
            else:
                tp = time_path(res.xy, rb.theta, rb.now, kin)
                arrive, end_theta = tp[-1].t, tp[-1].theta
            if arrive <= task.latest + 1e-6 and (best is None or arrive < best[0]):
                best = (arrive, i, res.xy, end_theta)
        if best is None:
            continue
        arrive, i, xy, end_theta = best
        rb = fleet[i]
        done = max(arrive, task.earliest) + task.service_time
        outcomes[task.task_id] = TaskOutcome(task.task_id, task.earliest, task.latest, arrive, done)
        rb.kept.append((task, xy))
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


# ---------------------------------------------------------------- statistics


def wilcoxon_signed_rank(x: Sequence[float], y: Sequence[float]) -> float:
    """Two-sided p-value of the paired Wilcoxon signed-rank test (Wilcoxon 1945).

    Zero differences are dropped; ties get average ranks. Exact (the permutation
    distribution of the rank sum, ties included) for up to 60 non-zero pairs, a
    normal approximation with tie and continuity correction beyond.
    """
    d = np.asarray(x, dtype=float) - np.asarray(y, dtype=float)
    d = d[np.abs(d) > 1e-12 * max(1.0, float(np.abs(d).max(initial=0.0)))]
    n = len(d)
    if n == 0:
        return 1.0
    a = np.abs(d)
    order = np.argsort(a, kind="stable")
    ranks = np.empty(n)
    i = 0
    sa = a[order]
    while i < n:
        j = i
        while j + 1 < n and math.isclose(sa[j + 1], sa[i], rel_tol=1e-9, abs_tol=1e-12):
            j += 1
        ranks[order[i : j + 1]] = (i + j) / 2.0 + 1.0
        i = j + 1
    w_plus = float(ranks[d > 0].sum())
    if n <= 60:
        r2 = np.rint(2 * ranks).astype(np.int64)  # average ranks are multiples of 1/2
        total = int(r2.sum())
        dist = np.zeros(total + 1)
        dist[0] = 1.0
        for r in r2:
            dist[r:] = dist[r:] + dist[: total + 1 - r].copy()
        dist /= dist.sum()
        w2 = int(round(2 * w_plus))
        lo = float(dist[: w2 + 1].sum())
        hi = float(dist[w2:].sum())
        return min(1.0, 2.0 * min(lo, hi))
    mean = n * (n + 1) / 4.0
    _, counts = np.unique(ranks, return_counts=True)
    var = n * (n + 1) * (2 * n + 1) / 24.0 - float((counts**3 - counts).sum()) / 48.0
    z = (abs(w_plus - mean) - 0.5) / math.sqrt(var)
    return min(1.0, math.erfc(z / math.sqrt(2.0)))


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


def _ms(v: Sequence[float]) -> tuple[float, float]:
    a = np.asarray(v, dtype=float)
    return (float(a.mean()), float(a.std())) if len(a) else (math.nan, math.nan)


def summarise(runs: list[MethodRun]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Rows of Tables I and II (mean, std per method; p-values vs ACO on paired runs)."""
    by: dict[str, dict[int, MethodRun]] = {}
    for r in runs:
        by.setdefault(r.method, {})[r.scenario] = r
    aco = by.get("ACO", {})
    t1, t2 = [], []
    for m in METHODS:
        rs = list(by.get(m, {}).values())
        if not rs:
            continue
        base = {"method": m, "runs": len(rs)}
        row1 = dict(base)
        for name, attr in (
            ("length_m", "length"),
            ("time_s", "seconds"),
            ("turning_rad", "mean_turn"),
            ("total_turn_rad", "total_turn"),
            ("smoothness", "smoothness"),
        ):
            row1[name], row1[name + "_std"] = _ms([getattr(r, attr) for r in rs])
        row2 = dict(base)
        for name, attr in (
            ("completion_pct", "completion"),
            ("makespan_s", "makespan"),
            ("time_s", "seconds"),
            ("F", "objective"),
        ):
            row2[name], row2[name + "_std"] = _ms([getattr(r, attr) for r in rs])
        row2["failures"] = sum(1 for r in rs if r.failure)
        if m != "ACO" and aco:
            common = sorted(set(aco) & set(by[m]))
            for row, attrs in (
                (row1, ("length", "mean_turn", "smoothness", "seconds")),
                (row2, ("completion", "objective")),
            ):
                for attr in attrs:
                    row[f"p_{attr}"] = wilcoxon_signed_rank(
                        [getattr(aco[s], attr) for s in common],
                        [getattr(by[m][s], attr) for s in common],
                    )
        t1.append(row1)
        t2.append(row2)
    return t1, t2


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def _pm(row: dict[str, Any], key: str, digits: int) -> str:
    return f"{row[key]:.{digits}f} ± {row[key + '_std']:.{digits}f}"


def _p(row: dict[str, Any], key: str) -> str:
    v = row.get(key)
    return "—" if v is None else (f"{v:.2g}" if v >= 1e-4 else "<1e-4")


def table1_md(rows: list[dict[str, Any]]) -> str:
    out = [
        "| Method | runs | Length (m) | Time (s) | Turning (rad) | Total turn (rad) | "
        "Smoothness (rad) | p length | p turning | p smooth | p time |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        out.append(
            f"| {r['method']} | {r['runs']} | {_pm(r, 'length_m', 2)} | "
            f"{_pm(r, 'time_s', 3)} | {_pm(r, 'turning_rad', 4)} | "
            f"{_pm(r, 'total_turn_rad', 2)} | {_pm(r, 'smoothness', 4)} | "
            f"{_p(r, 'p_length')} | {_p(r, 'p_mean_turn')} | {_p(r, 'p_smoothness')} | "
            f"{_p(r, 'p_seconds')} |"
        )
    return "\n".join(out) + "\n"


def table2_md(rows: list[dict[str, Any]]) -> str:
    out = [
        "| Method | runs | Task completion (%) | Makespan (s) | Time (s) | F (eq. 8) | "
        "p completion | p F |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        out.append(
            f"| {r['method']} | {r['runs']} | {_pm(r, 'completion_pct', 1)} | "
            f"{_pm(r, 'makespan_s', 2)} | {_pm(r, 'time_s', 3)} | {_pm(r, 'F', 3)} | "
            f"{_p(r, 'p_completion')} | {_p(r, 'p_objective')} |"
        )
    return "\n".join(out) + "\n"


def fig1(ctx: Context, sc: Scenario, run: MethodRun, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g = ctx.grid
    fig, ax = plt.subplots(figsize=(7, 7))
    ax.imshow(
        g.occupied,
        origin="lower",
        cmap="Greys",
        extent=(g.origin[0], g.origin[0] + g.width_m, g.origin[1], g.origin[1] + g.height_m),
    )
    colors = ["tab:blue", "tab:orange", "tab:purple", "tab:cyan", "tab:olive", "tab:brown"]
    for k, (r, p) in enumerate(zip(sc.problem.robots, run.paths, strict=True)):
        col = colors[k % len(colors)]
        ax.plot(p[:, 0], p[:, 1], "-", color=col, lw=2, label=f"ACO path {r.robot_id}")
        ax.plot([r.x], [r.y], "s", color=col, ms=10)
    outc = {o.task_id: o for o in run.outcomes}
    stacked: dict[tuple[float, float], int] = {}  # tasks at one station: labels one above another
    for t, (x, y) in zip(sc.problem.tasks, sc.points, strict=True):
        level = stacked.get((x, y), 0)
        stacked[(x, y)] = level + 1
        o = outc[t.task_id]
        ok = o.on_time
        ax.plot([x], [y], "o", color="tab:red" if ok else "0.6", ms=8)
        lab = f"{t.task_id} [{t.earliest:.0f},{t.latest:.0f}]"
        if o.arrival is not None:
            lab += f" @{o.arrival:.1f}"
        ax.annotate(lab, (x, y), fontsize=6, xytext=(3, 3 + 7 * level), textcoords="offset points")
    ax.set_title(
        f"ACO trajectory, scenario {sc.index}: {sc.n_tasks} tasks, "
        f"{run.served} served in window (red), length {run.length:.1f} m"
    )
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def route_length(prep: Prepared, routes: Sequence[Sequence[int]]) -> float:
    """Path length of instance routes on the roadmap (sum of the leg lengths)."""
    tab = prep.api.tables
    L = next(iter(tab.by_kin.values())).length
    m = tab.m
    total = 0.0
    for v, r in enumerate(routes):
        prev = v  # leg-table endpoint: robots 0..m-1, then problem task k at m + k
        for j in r:
            here = m + prep.api.task_index[j - m]
            total += float(L[prev, here])
            prev = here
    return total


Curve = list[tuple[int, int, float]]


def convergence(sc: Scenario, iterations: int, seed: int) -> dict[str, Curve]:
    """(evaluations so far, served, path length) of the incumbent after each iteration."""
    prep = prepare(sc.problem)
    assert prep.inst is not None
    inst = prep.inst
    curves: dict[str, list[tuple[int, int, float]]] = {"ACO": [], "GA": [], "PSO": []}

    def on_aco(info: Any) -> None:
        curves["ACO"].append(
            (
                aco_evaluations(info.iteration),
                info.best.served,
                route_length(prep, info.best.routes),
            )
        )

    api.plan(
        sc.problem,
        MaxIterations(iterations),
        seed,
        AcoConfig(n_ants=N_ANTS, max_iterations=iterations),
        on_iteration=on_aco,
    )
    budget = aco_evaluations(iterations)
    for name, fn, k in (("GA", solve_ga, 1), ("PSO", solve_pso, 2)):
        res = fn(inst, budget, np.random.default_rng([seed, k]))
        curves[name] = [
            (h.evaluations, -h.key[0], route_length(prep, h.routes)) for h in res.history
        ]
    return curves


def fig2(curves: dict[str, list[tuple[int, int, float]]], n_tasks: int, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for name, pts in curves.items():
        if not pts:
            continue
        it = [p[0] / N_ANTS for p in pts]
        a1.step(it, [p[1] for p in pts], where="post", label=name)
        a2.step(it, [p[2] for p in pts], where="post", label=name)
    # Log x: with 20 solutions per iteration most of the progress happens early.
    a2.set_xscale("log")
    a1.set_ylabel(f"tasks served in window (of {n_tasks})")
    a2.set_ylabel("path length of the best solution (m)")
    a2.set_xlabel(
        f"iteration = {N_ANTS} evaluated solutions (ACO: one colony of "
        f"{N_ANTS} ants; GA/PSO: evaluations / {N_ANTS})"
    )
    a1.legend()
    a1.set_title("Incumbent per iteration (best = most served, then least F)")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def warm_up(ctx: Context) -> None:
    """Compile the ACO's numba kernels before anything is timed."""
    sc = make_scenario(ctx, 10_000, 0, (5, 5))
    api.plan(sc.problem, MaxIterations(2), 0, AcoConfig(n_ants=2))


def run_benchmark(
    out: Path,
    runs: int = 50,
    tasks: tuple[int, int] = (5, 20),
    seed: int = 0,
    iterations: int = TABLE_ITERATIONS,
    fig2_iterations: int = FIG2_ITERATIONS,
    exact_max: int | None = None,
    kin: Kinematics = KIN,
    robots: int = 1,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run the whole benchmark and write the tables and figures into `out`."""
    out.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda s: None)
    ctx = make_context()
    warm_up(ctx)
    all_runs: list[MethodRun] = []
    if exact_max is None:
        # The DP combines per-vehicle subsets; with several robots it explodes sooner.
        exact_max = EXACT_MAX if robots == 1 else EXACT_MAX_FLEET
    scenarios = [make_scenario(ctx, i, seed, tasks, kin, robots) for i in range(runs)]
    (out / "setup.txt").write_text(
        f"runs={runs} tasks={tasks[0]}-{tasks[1]} robots={robots} seed={seed} "
        f"iterations={iterations} exact_max={exact_max} "
        f"ants={N_ANTS} evaluations/run={aco_evaluations(iterations)} "
        f"fig2_iterations={fig2_iterations}\n"
        f"max_speed={kin.max_speed} m/s accel={kin.max_accel} decel={kin.max_decel} m/s^2 "
        f"rotation_rate={kin.rotation_rate:.4f} rad/s footprint={FOOTPRINT.length}x"
        f"{FOOTPRINT.width} m\nwindows: sorted pair of U[{WINDOW[0]:g}, {WINDOW[1]:g}] s, "
        f"width >= {MIN_WIDTH:g} s; service {SERVICE:g} s\n"
    )
    t0 = time.perf_counter()
    fig1_pick: tuple[Scenario, MethodRun] | None = None
    for i, sc in enumerate(scenarios):
        rs = run_scenario(ctx, sc, seed, iterations, exact_max)
        all_runs += rs
        aco = next(r for r in rs if r.method == "ACO")
        if fig1_pick is None or sc.n_tasks > fig1_pick[0].n_tasks:
            fig1_pick = (sc, aco)
        el = time.perf_counter() - t0
        say(
            f"[{'#' * int(30 * (i + 1) / runs):<30}] {i + 1}/{runs} runs "
            f"(n={sc.n_tasks}, {el:.0f} s elapsed, ~{el / (i + 1) * (runs - i - 1):.0f} s left)"
        )
    t1, t2 = summarise(all_runs)
    _write_csv(out / "table1.csv", t1)
    _write_csv(out / "table2.csv", t2)
    (out / "table1.md").write_text(table1_md(t1))
    (out / "table2.md").write_text(table2_md(t2))
    _write_csv(
        out / "runs.csv",
        [{k: v for k, v in r.__dict__.items() if k not in ("path", "outcomes")} for r in all_runs],
    )
    assert fig1_pick is not None
    fig1(ctx, fig1_pick[0], fig1_pick[1], out / "fig1.png")
    say(f"fig2: ACO, GA, PSO for {fig2_iterations} iterations on a {tasks[1]}-task scenario")
    sc2 = make_scenario(ctx, 20_000, seed, (tasks[1], tasks[1]), kin, robots)
    curves = convergence(sc2, fig2_iterations, seed)
    fig2(curves, sc2.n_tasks, out / "fig2.png")
    return {"table1": t1, "table2": t2, "runs": all_runs, "seconds": time.perf_counter() - t0}


def main(argv: Sequence[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=50)
    p.add_argument("--tasks", default="5-20")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="bench-paper")
    p.add_argument("--iterations", type=int, default=TABLE_ITERATIONS)
    p.add_argument("--fig2-iterations", type=int, default=FIG2_ITERATIONS)
    p.add_argument("--max-speed", type=float, default=KIN.max_speed)
    p.add_argument("--rotation-rate", type=float, default=KIN.rotation_rate)
    p.add_argument("--robots", type=int, default=1)
    a = p.parse_args(argv)
    lo, hi = parse_range(a.tasks)
    res = run_benchmark(
        Path(a.out),
        a.runs,
        (lo, hi),
        a.seed,
        a.iterations,
        a.fig2_iterations,
        kin=kinematics(a.max_speed, a.rotation_rate),
        robots=a.robots,
        progress=lambda s: print(s, file=sys.stderr),
    )
    print(table1_md(res["table1"]))
    print(table2_md(res["table2"]))
    return 0


def kinematics(max_speed: float, rotation_rate: float) -> Kinematics:
    """The robot: `max_speed` m/s reached in one second (accel = decel = max_speed)."""
    return Kinematics(
        max_speed=max_speed, max_accel=max_speed, max_decel=max_speed, rotation_rate=rotation_rate
    )


def parse_range(text: str) -> tuple[int, int]:
    """'5-20' -> (5, 20); '8' -> (8, 8)."""
    parts = text.split("-")
    try:
        lo, hi = (int(parts[0]), int(parts[-1])) if len(parts) in (1, 2) else (0, -1)
    except ValueError:
        raise ValueError(f"--tasks: expected N or LO-HI, got {text!r}") from None
    if not 1 <= lo <= hi:
        raise ValueError(f"--tasks: expected 1 <= LO <= HI, got {text!r}")
    return lo, hi


__all__ = ["kinematics", "main", "parse_range", "run_benchmark", "wilcoxon_signed_rank"]

if __name__ == "__main__":
    sys.exit(main())
