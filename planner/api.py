"""`plan(problem, stop, seed, params) -> PlanResult`: the planner's public entry point.

Steps: turn-aware leg tables on the roadmap (planner.legs), tasks no robot can reach
or reach in time set aside with the reason, the rest sequenced by the ACO on a
`SeqInstance` whose arc costs are the normalised terms of eq. (8)
(planner.objective), and the sequences expanded into timed waypoint paths
(planner.paths) scored with planner.metrics.

Heterogeneous fleets: the instance has one travel matrix, so task-to-task legs
take the slowest robot's time (a schedule that holds for every robot); each robot's
own legs from its start pose and its expanded path use its own kinematics.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from planner.errors import ProblemError, RoadmapError
from planner.legs import (
    Endpoint,
    LegTable,
    build_leg_table,
    endpoint_for_pose,
    endpoint_for_station,
)
from planner.metrics import FleetMetrics, TaskOutcome, fleet_metrics
from planner.objective import (
    Normalisers,
    arc_cost,
    makespan_weight,
    objective_F,
    reference_normalisers,
)
from planner.paths import RobotRoute, expand_route
from planner.problem import PlanningProblem, TaskRequest
from planner.seq import IterationInfo, SeqInstance, StoppingRule, solve
from schemas.config import AcoConfig, Kinematics, ObjectiveWeights

REASON_UNREACHABLE = "unreachable: no path from any robot"
REASON_CONFLICT = "not scheduled: conflicts with other tasks' windows"


@dataclass(frozen=True)
class PlanResult:
    """Routes per robot, the tasks left out with a reason, and how good the plan is."""

    routes: dict[str, RobotRoute]
    unserved: dict[str, str]  # task_id -> reason
    served: int
    on_time: int
    objective: float  # F of eq. (8) on the expanded paths
    metrics: FleetMetrics
    weights: ObjectiveWeights
    normalisers: Normalisers
    history: tuple[tuple[int, float, int, float], ...]  # (iteration, s, served, cost)
    iterations: int
    seconds: float  # the sequencing solver's wall time
    total_seconds: float = 0.0  # plan() end to end: leg tables, solver, expansion

    def assignment(self) -> dict[str, list[str]]:
        """{robot_id: [task_id, ...]}: the sequences, e.g. as the next warm start."""
        return {rid: list(r.task_ids) for rid, r in self.routes.items()}


@dataclass(frozen=True)
class _Tables:
    """Leg tables of a problem: endpoints 0..m-1 robots, m..m+k-1 tasks."""

    by_kin: dict[Kinematics, LegTable]
    robot_kin: tuple[Kinematics, ...]
    m: int


def _endpoints(problem: PlanningProblem) -> list[Endpoint]:
    rm = problem.roadmap
    eps = []
    for i, r in enumerate(problem.robots):
        try:
            eps.append(endpoint_for_pose(rm, r.x, r.y, r.theta))
        except RoadmapError as exc:
            raise ProblemError(f"robots[{i}] {r.robot_id!r} start: {exc}") from None
    eps += [endpoint_for_station(rm, t.station) for t in problem.tasks]
    return eps


def _tables(problem: PlanningProblem) -> _Tables:
    eps = _endpoints(problem)
    kins = tuple(r.kinematics for r in problem.robots)
    by_kin = {k: build_leg_table(problem.roadmap, eps, k, problem.turn_threshold)
              for k in dict.fromkeys(kins)}
    return _Tables(by_kin, kins, len(problem.robots))


def _earliest_arrivals(problem: PlanningProblem, tab: _Tables) -> np.ndarray:
    """Per task: the earliest any robot can be there, driving straight to it (inf: never)."""
    m = tab.m
    out = np.full(len(problem.tasks), np.inf)
    # One row a robot: 200 robots x 500 tasks one cell at a time took 0.95 s a run.
    for r, robot in enumerate(problem.robots):
        row = tab.by_kin[tab.robot_kin[r]].time[r, m:m + len(problem.tasks)]
        np.minimum(out, robot.ready_at + row, out=out)
    return out


def earliest_arrival(problem: PlanningProblem, task_id: str) -> float:
    """Earliest fleet time any robot of `problem` can reach `task_id` (inf: unreachable).

    The dispatcher's intake check: a task whose window closes before this cannot be
    served by any plan.
    """
    ids = [t.task_id for t in problem.tasks]
    if task_id not in ids:
        raise ProblemError(f"task {task_id!r}: not in the problem")
    return float(_earliest_arrivals(problem, _tables(problem))[ids.index(task_id)])


def _seq_instance(problem: PlanningProblem, tab: _Tables, keep: list[int],
                  norm: Normalisers) -> tuple[SeqInstance, list[int]]:
    """Instance over robots + the kept tasks; returns it and endpoint index per node."""
    m = tab.m
    nodes = list(range(m)) + [m + k for k in keep]
    idx = np.asarray(nodes)
    first = next(iter(tab.by_kin.values()))
    sub = np.ix_(idx, idx)
    travel = np.max([t.travel[sub] for t in tab.by_kin.values()], axis=0)
    length, turns, f4 = first.length[sub].copy(), first.turns[sub].copy(), first.f4[sub].copy()
    # A robot's own row comes from its own kinematics.
    for r, kin in enumerate(tab.robot_kin):
        t = tab.by_kin[kin]
        row = np.asarray(nodes)
        travel[r] = t.travel[r, row]
        length[r], turns[r], f4[r] = t.length[r, row], t.turns[r, row], t.f4[r, row]
    n = len(nodes)
    earliest = np.zeros(n)
    latest = np.full(n, np.inf)
    service = np.zeros(n)
    for pos, k in enumerate(keep):
        task = problem.tasks[k]
        earliest[m + pos] = task.earliest
        latest[m + pos] = task.latest
        service[m + pos] = task.service_time
    w = problem.weights
    # A bound on tasks per route is the kernels' capacity, with every task a load of 1.
    cap = problem.max_tasks_per_robot
    demand = None if cap is None else np.concatenate([np.zeros(m), np.ones(n - m)])
    inst = SeqInstance(
        travel=travel,
        cost=arc_cost(length, turns, f4, w, norm),
        earliest=earliest,
        latest=latest,
        service=service,
        starts=np.arange(m),
        ready=np.asarray([r.ready_at for r in problem.robots], dtype=float),
        ends=np.full(m, -1),
        tasks=np.arange(m, n),
        demand=demand,
        capacity=None if cap is None else float(cap),
        makespan_weight=makespan_weight(w, norm),
        turn_penalty=np.where(np.isfinite(turns), turns, 0.0),
    )
    return inst, nodes


def _warm_routes(problem: PlanningProblem, warm: PlanResult | Mapping[str, Sequence[str]],
                 keep: list[int]) -> list[list[int]]:
    """A warm start as instance routes; tasks gone or set aside are dropped."""
    seqs = warm.assignment() if isinstance(warm, PlanResult) else warm
    m = len(problem.robots)
    node_of = {problem.tasks[k].task_id: m + pos for pos, k in enumerate(keep)}
    used: set[int] = set()
    routes: list[list[int]] = []
    for robot in problem.robots:
        route = []
        for tid in seqs.get(robot.robot_id, ()):
            node = node_of.get(tid)
            if node is not None and node not in used:
                used.add(node)
                route.append(node)
        routes.append(route)
    return routes


@dataclass(frozen=True)
class Prepared:
    """A problem made ready for sequencing: what plan() hands the ACO.

    `instance` is None when no task survived the reachability and window checks;
    its task node j (j >= number of robots) is problem task `task_index[j - m]`.
    """

    instance: SeqInstance | None
    task_index: tuple[int, ...]  # problem task index of each instance task node
    unserved: dict[str, str]  # tasks set aside before sequencing, with the reason
    normalisers: Normalisers
    tables: _Tables


def prepare(problem: PlanningProblem) -> Prepared:
    """Leg tables, tasks set aside with their reason, and the SeqInstance of the rest."""
    tab = _tables(problem)
    m, tasks = tab.m, problem.tasks
    arrive = _earliest_arrivals(problem, tab)
    unserved: dict[str, str] = {}
    keep: list[int] = []
    for k, task in enumerate(tasks):
        if not math.isfinite(arrive[k]):
            unserved[task.task_id] = REASON_UNREACHABLE
        elif arrive[k] > task.latest + 1e-9:
            unserved[task.task_id] = (
                f"infeasible window: earliest possible arrival {arrive[k]:.1f} s > "
                f"latest {task.latest:.1f} s")
        else:
            keep.append(k)
    first_done = np.asarray([max(arrive[k], t.earliest) + t.service_time
                             for k, t in enumerate(tasks)])
    first = next(iter(tab.by_kin.values()))
    norm = reference_normalisers(first.length, first.turns, first.f4,
                                 np.where(np.isfinite(arrive), first_done, np.inf),
                                 problem.start_time, np.arange(m, m + len(tasks)))
    inst = _seq_instance(problem, tab, keep, norm)[0] if keep else None
    return Prepared(inst, tuple(keep), unserved, norm, tab)


def plan(
    problem: PlanningProblem,
    stop: StoppingRule,
    seed: int = 0,
    params: AcoConfig | None = None,
    warm_start: PlanResult | Mapping[str, Sequence[str]] | None = None,
    on_iteration: Callable[[IterationInfo], None] | None = None,
    insert_only: bool = False,
) -> PlanResult:
    """Plan `problem`: routes serving the most tasks on time, then the least F.

    `insert_only`: keep `warm_start`'s sequences and insert the other tasks at their
    cheapest feasible places, without searching (`planner.seq.solve`)."""
    t0 = time.perf_counter()
    params = params if params is not None else AcoConfig()
    prep = prepare(problem)
    m = prep.tables.m
    keep = list(prep.task_index)
    routes_idx: list[list[int]] = [[] for _ in range(m)]
    history: tuple[tuple[int, float, int, float], ...] = ()
    iterations, seconds = 0, 0.0
    if prep.instance is not None:
        warm = _warm_routes(problem, warm_start, keep) if warm_start is not None else None
        res = solve(prep.instance, stop, np.random.default_rng(seed), params, warm_start=warm,
                    on_iteration=on_iteration, insert_only=insert_only)
        history, iterations, seconds = res.history, res.iterations, res.seconds
        routes_idx = routes_from_solution(prep, res.best.routes)
    res_plan = result_from_routes(problem, prep, routes_idx, history, iterations, seconds)
    return replace(res_plan, total_seconds=time.perf_counter() - t0)


def routes_from_solution(prep: Prepared, routes: Sequence[Sequence[int]]) -> list[list[int]]:
    """Instance routes (task nodes) as problem task indices per robot."""
    m = prep.tables.m
    return [[prep.task_index[j - m] for j in r] for r in routes]


def result_from_routes(problem: PlanningProblem, prep: Prepared, routes_idx: list[list[int]],
                       history: tuple[tuple[int, float, int, float], ...] = (),
                       iterations: int = 0, seconds: float = 0.0) -> PlanResult:
    """Expand per-robot sequences (problem task indices) into a PlanResult."""
    unserved = dict(prep.unserved)
    scheduled = {k for r in routes_idx for k in r}
    for k in prep.task_index:
        if k not in scheduled:
            unserved[problem.tasks[k].task_id] = REASON_CONFLICT
    return _assemble(problem, prep.tables, routes_idx, unserved, prep.normalisers, history,
                     iterations, seconds)


def _assemble(problem: PlanningProblem, tab: _Tables, routes_idx: list[list[int]],
              unserved: dict[str, str], norm: Normalisers,
              history: tuple[tuple[int, float, int, float], ...], iterations: int,
              seconds: float) -> PlanResult:
    m = tab.m
    routes: dict[str, RobotRoute] = {}
    reached: dict[str, tuple[float, float]] = {}
    for r, robot in enumerate(problem.robots):
        legs_tab = tab.by_kin[robot.kinematics]
        seq: list[TaskRequest] = [problem.tasks[k] for k in routes_idx[r]]
        ends = [m + k for k in routes_idx[r]]
        prev = ([r] + ends)[: len(ends)]
        legs = []
        heading = robot.theta
        for a, b in zip(prev, ends, strict=True):
            # From a station, take the leg for the heading the robot really stands with
            # there (the one the schedule's travel time bounds).
            leg = legs_tab.leg(a, b) if a == r else legs_tab.leg_after(a, b, heading)
            if leg is None:
                raise ProblemError(f"robot {robot.robot_id!r}: no leg {a} -> {b} in the plan")
            legs.append(leg)
            if leg.arrive_heading is not None:
                heading = leg.arrive_heading
        route = expand_route(robot, seq, legs, problem.turn_threshold)
        routes[robot.robot_id] = route
        for rt in route.tasks:
            reached[rt.task_id] = (rt.arrival, rt.end)
    outcomes = []
    for t in problem.tasks:
        arr, done = reached.get(t.task_id, (None, None))
        outcomes.append(TaskOutcome(t.task_id, t.earliest, t.latest, arr, done))
    fm = fleet_metrics([rt.xy for rt in routes.values()], outcomes, problem.turn_threshold,
                       start=problem.start_time,
                       curvatures=[rt.curvature for rt in routes.values()])
    return PlanResult(
        routes=routes,
        unserved=dict(sorted(unserved.items())),
        served=fm.served,
        on_time=fm.on_time,
        objective=objective_F(fm, problem.weights, norm),
        metrics=fm,
        weights=problem.weights,
        normalisers=norm,
        history=history,
        iterations=iterations,
        seconds=seconds,
    )


__all__ = [
    "PlanResult", "Prepared", "REASON_CONFLICT", "REASON_UNREACHABLE", "earliest_arrival", "plan",
    "prepare", "result_from_routes", "routes_from_solution",
]
