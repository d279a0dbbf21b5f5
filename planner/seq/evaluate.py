"""Evaluation of routes: times, cost, feasibility (the definition in instance.py).

``evaluate`` is what the solver's results are reported with; ``check_solution``
is a second, deliberately plain implementation used by the tests to check the
solver and ``evaluate`` independently.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner.seq.instance import SeqInstance, SeqSolution

# Times are sums of floats (e.g. Solomon distances in tenths): a window met exactly
# must not fail on rounding.  Looser than the solver's 1e-9 so whatever it accepts passes.
TOL = 1e-6

__all__ = ["Evaluation", "evaluate", "check_solution", "to_solution", "unserved_reasons"]


@dataclass(frozen=True)
class Evaluation:
    served: int  # tasks visited inside their windows
    cost: float  # arc costs + makespan_weight * makespan
    arc_cost: float
    makespan: float
    feasible: bool  # every visit on time, capacity kept, ends reached, no task twice
    arrival: np.ndarray  # (n,) arrival time at each task node, NaN if not visited
    start: np.ndarray  # (n,) service start at each task node, NaN if not visited
    completion: np.ndarray  # (m,) completion time of each vehicle
    violations: tuple[str, ...]


def evaluate(inst: SeqInstance, routes: Sequence[Sequence[int]]) -> Evaluation:
    """Times, cost and feasibility of ``routes`` (one task sequence per vehicle)."""
    n, m = inst.n_nodes, inst.n_vehicles
    if len(routes) != m:
        raise ValueError(f"routes: expected {m} routes (one per vehicle), got {len(routes)}")
    is_task = np.zeros(n, dtype=bool)
    is_task[inst.tasks] = True
    arrival = np.full(n, np.nan)
    start = np.full(n, np.nan)
    completion = np.zeros(m)
    seen: set[int] = set()
    violations: list[str] = []
    arc_cost = 0.0
    served = 0
    for v, route in enumerate(routes):
        s, e = int(inst.starts[v]), int(inst.ends[v])
        depart = max(float(inst.ready[v]), float(inst.earliest[s])) + float(inst.service[s])
        load = 0.0
        prev = s
        for raw in route:
            j = int(raw)
            if not (0 <= j < n and is_task[j]):
                violations.append(f"vehicle {v}: node {j} is not a task")
                continue
            if j in seen:
                violations.append(f"vehicle {v}: task {j} visited twice")
            seen.add(j)
            arr = depart + float(inst.travel[prev, j])
            arc_cost += float(inst.cost[prev, j])
            arrival[j] = arr
            start[j] = max(arr, float(inst.earliest[j]))
            if arr > inst.latest[j] + TOL:
                violations.append(
                    f"vehicle {v}: task {j} reached at {arr:g} > latest {inst.latest[j]:g}"
                )
            else:
                served += 1
            if inst.demand is not None:
                load += float(inst.demand[j])
            depart = start[j] + float(inst.service[j])
            prev = j
        if inst.capacity is not None and inst.demand is not None and load > inst.capacity + TOL:
            violations.append(f"vehicle {v}: load {load:g} > capacity {inst.capacity:g}")
        if e >= 0:
            if prev == s and s == e:
                completion[v] = depart if route else float(inst.ready[v])
            else:
                arr = depart + float(inst.travel[prev, e])
                arc_cost += float(inst.cost[prev, e])
                if arr > inst.latest[e] + TOL:
                    violations.append(
                        f"vehicle {v}: end {e} reached at {arr:g} > latest {inst.latest[e]:g}"
                    )
                completion[v] = arr
        else:
            completion[v] = depart if route else float(inst.ready[v])
    makespan = float(completion.max()) if m else 0.0
    return Evaluation(
        served=served,
        cost=arc_cost + inst.makespan_weight * makespan,
        arc_cost=arc_cost,
        makespan=makespan,
        feasible=not violations,
        arrival=arrival,
        start=start,
        completion=completion,
        violations=tuple(violations),
    )


def to_solution(inst: SeqInstance, routes: Sequence[Sequence[int]]) -> SeqSolution:
    """Evaluate ``routes`` and package them as a SeqSolution."""
    ev = evaluate(inst, routes)
    visited = {int(j) for r in routes for j in r}
    unserved = tuple(int(j) for j in inst.tasks if int(j) not in visited)
    return SeqSolution(
        routes=tuple(tuple(int(j) for j in r) for r in routes),
        served=ev.served,
        cost=ev.cost,
        feasible=ev.feasible,
        unserved=unserved,
    )


def check_solution(inst: SeqInstance, routes: Sequence[Sequence[int]]) -> tuple[bool, float, int]:
    """Plain re-computation for tests: (feasible, cost, served), no shared code with evaluate."""
    tasks = set(int(t) for t in inst.tasks)
    flat = [int(j) for r in routes for j in r]
    ok = (
        len(flat) == len(set(flat))
        and all(j in tasks for j in flat)
        and len(routes) == len(inst.starts)
    )
    total = 0.0
    finish = []
    for v in range(len(inst.starts)):
        nodes = [int(inst.starts[v])] + [int(j) for j in routes[v]]
        closed = int(inst.ends[v]) >= 0
        if closed and not (len(nodes) == 1 and nodes[0] == int(inst.ends[v])):
            nodes.append(int(inst.ends[v]))
        t = max(inst.ready[v], inst.earliest[nodes[0]])
        t_done = t + inst.service[nodes[0]] if routes[v] else inst.ready[v]
        for a, b in zip(nodes[:-1], nodes[1:], strict=True):
            total += inst.cost[a][b]
            arrive = t + inst.service[a] + inst.travel[a][b]
            if arrive > inst.latest[b] + TOL:
                ok = False
            t = max(arrive, inst.earliest[b])
            t_done = (
                arrive
                if (closed and b == nodes[-1] and b == int(inst.ends[v]))
                else t + inst.service[b]
            )
        if inst.demand is not None and inst.capacity is not None:
            if sum(inst.demand[j] for j in routes[v]) > inst.capacity + TOL:
                ok = False
        finish.append(float(t_done))
    total += inst.makespan_weight * max(finish)
    return ok, float(total), len(flat) if ok else -1


def unserved_reasons(inst: SeqInstance, solution: SeqSolution) -> dict[int, str]:
    """Why each unserved task is left out, in words a dispatcher can show.

    A task is ``unreachable`` when every vehicle's travel time to it is infinite,
    ``window`` when even a vehicle driving straight from its start arrives after
    the window closes (or cannot get back to its end in time), ``capacity`` when
    its demand alone exceeds a vehicle, else it ``conflicts`` with the served
    tasks: no feasible place in the plan without dropping more of them.
    """
    out: dict[int, str] = {}
    for j in solution.unserved:
        direct_ok = False
        reachable = False
        for v in range(inst.n_vehicles):
            s, e = int(inst.starts[v]), int(inst.ends[v])
            t = max(float(inst.ready[v]), float(inst.earliest[s])) + float(inst.service[s])
            if not np.isfinite(inst.travel[s, j]):
                continue
            reachable = True
            arr = t + float(inst.travel[s, j])
            done = max(arr, float(inst.earliest[j])) + float(inst.service[j])
            back = e < 0 or done + float(inst.travel[j, e]) <= inst.latest[e]
            if arr <= inst.latest[j] and back:
                direct_ok = True
        demand_ok = (
            inst.demand is None or inst.capacity is None or inst.demand[j] <= inst.capacity + 1e-9
        )
        if not reachable:
            out[j] = f"unreachable: no vehicle can travel to node {j}"
        elif not demand_ok:
            assert inst.demand is not None
            out[j] = (
                f"capacity: demand {inst.demand[j]:g} exceeds vehicle capacity {inst.capacity:g}"
            )
        elif not direct_ok:
            out[j] = (
                f"window: no vehicle can reach node {j} by {inst.latest[j]:g} "
                f"(and still reach its end in time), even going there first"
            )
        else:
            out[j] = f"conflicts: node {j} does not fit in the plan without dropping served tasks"
    return out
