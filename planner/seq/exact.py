"""Exact optimum of small SeqInstances by dynamic programming (for tests and reference rows).

Per vehicle, a Held-Karp DP over (visited subset, last task) keeps the Pareto
set of (departure time, cost) labels: waiting is free, so an earlier departure
with a lower cost dominates.  Every feasible subset's best completed routes are
then combined over vehicles by a DP over disjoint subsets, maximising tasks
served and then minimising cost + makespan_weight * makespan.  Exponential in
general (fine up to ~12 tasks with wide windows); tight windows, as in the
paper's [5 s, 30 s] tasks, prune most subsets so 20 tasks can be feasible.
"""

from __future__ import annotations

from planner.errors import PlannerError
from planner.seq.evaluate import to_solution
from planner.seq.instance import SeqInstance, SeqSolution

__all__ = ["solve_exact", "MAX_EXACT_TASKS"]

MAX_EXACT_TASKS = 24
_EPS = 1e-9

Label = tuple[float, float, tuple[int, ...]]  # (completion, cost, route)


def _pareto_add(front: list[Label], lab: Label) -> None:
    t, c, _ = lab
    for t2, c2, _ in front:
        if t2 <= t + _EPS and c2 <= c + _EPS:
            return
    front[:] = [x for x in front if not (t <= x[0] + _EPS and c <= x[1] + _EPS)]
    front.append(lab)


def _vehicle_routes(inst: SeqInstance, v: int) -> dict[int, list[Label]]:
    """mask -> Pareto (completion, cost, route) of complete feasible routes of vehicle v."""
    tasks = [int(t) for t in inst.tasks]
    k = len(tasks)
    T, C, E, L, S = inst.travel, inst.cost, inst.earliest, inst.latest, inst.service
    s, e = int(inst.starts[v]), int(inst.ends[v])
    dep0 = max(float(inst.ready[v]), float(E[s])) + float(S[s])
    cap = inst.capacity if inst.demand is not None else None
    dem = inst.demand
    # labels[(mask, last_index)] = list of (departure time, cost, route)
    labels: dict[tuple[int, int], list[Label]] = {}  # the first layer
    for a, j in enumerate(tasks):
        arr = dep0 + float(T[s, j])
        if arr <= L[j] + _EPS and (cap is None or dem is None or dem[j] <= cap + _EPS):
            labels[(1 << a, a)] = [(max(arr, float(E[j])) + float(S[j]), float(C[s, j]), (j,))]
    done: dict[int, list[Label]] = {}

    def close(mask: int, t: float, c: float, route: tuple[int, ...]) -> None:
        if e >= 0:
            last = route[-1] if route else s
            if not route and s == e:
                _pareto_add(done.setdefault(mask, []), (float(inst.ready[v]), 0.0, route))
                return
            t0 = dep0 if not route else t
            arr = t0 + float(T[last, e])
            if arr <= L[e] + _EPS:
                _pareto_add(done.setdefault(mask, []), (arr, c + float(C[last, e]), route))
        else:
            _pareto_add(done.setdefault(mask, []), (t if route else float(inst.ready[v]), c, route))

    close(0, dep0, 0.0, ())
    # layer by layer over the states that exist: tight windows keep this far below 2^k
    layer = labels
    while layer:
        nxt: dict[tuple[int, int], list[Label]] = {}
        for (mask, a), front in layer.items():
            i = tasks[a]
            load = None
            if cap is not None and dem is not None:
                load = sum(float(dem[tasks[b]]) for b in range(k) if mask >> b & 1)
            for t, c, route in front:
                close(mask, t, c, route)
                for b, j in enumerate(tasks):
                    if mask >> b & 1:
                        continue
                    if load is not None and cap is not None and dem is not None:
                        if load + float(dem[j]) > cap + _EPS:
                            continue
                    arr = t + float(T[i, j])
                    if arr > L[j] + _EPS:
                        continue
                    lab = (max(arr, float(E[j])) + float(S[j]), c + float(C[i, j]), route + (j,))
                    _pareto_add(nxt.setdefault((mask | 1 << b, b), []), lab)
        layer = nxt
    return done


def solve_exact(inst: SeqInstance) -> SeqSolution:
    """Lexicographic optimum (most served, then least cost); raises for too many tasks."""
    k = inst.n_tasks
    if k > MAX_EXACT_TASKS:
        raise PlannerError(f"solve_exact: {k} tasks is too many (at most {MAX_EXACT_TASKS})")
    m = inst.n_vehicles
    w = inst.makespan_weight
    # combo[mask] = Pareto (makespan, cost, routes) over vehicles 0..v-1 covering exactly mask
    combo: dict[int, list[tuple[float, float, tuple[tuple[int, ...], ...]]]] = {0: [(0.0, 0.0, ())]}
    for v in range(m):
        per = _vehicle_routes(inst, v)
        nxt: dict[int, list[tuple[float, float, tuple[tuple[int, ...], ...]]]] = {}
        for used, front in combo.items():
            for mask, routes in per.items():
                if mask & used:
                    continue
                for ms, c, rs in front:
                    for t, c2, r in routes:
                        lab = (max(ms, t), c + c2, rs + (r,))
                        bucket = nxt.setdefault(used | mask, [])
                        # the makespan only matters when it is weighted
                        if w == 0.0:
                            if not bucket or lab[1] < bucket[0][1] - _EPS:
                                bucket[:] = [lab]
                        else:
                            _pareto_add(bucket, lab)  # type: ignore[arg-type]
        combo = nxt
    best: tuple[int, float] | None = None
    best_routes: tuple[tuple[int, ...], ...] = tuple(() for _ in range(m))
    for mask, front in combo.items():
        served = bin(mask).count("1")
        for ms, c, rs in front:
            key = (-served, c + w * ms)
            if best is None or key < best:
                best, best_routes = key, rs
    return to_solution(inst, best_routes)
