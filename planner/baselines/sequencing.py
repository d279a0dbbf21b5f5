"""Task orders for the baselines, on the same `SeqInstance` (and so the same F) as the ACO.

- `decode`: a task permutation -> routes. Tasks are taken in permutation order and
  appended to the vehicle where they arrive earliest, skipped when no vehicle can
  reach them inside their window (hard windows, sec. II.B: a task that cannot be
  served is left out and reported unserved, as the ACO's allowed set does). GA and
  PSO search permutations through this decoder.
- `edf_routes`: the order the point-to-point planners (A*, Hybrid A*, RRT*) visit
  tasks in. The paper does not say how they handle several tasks; we use
  earliest-deadline-first (sort by `latest`, ties by `earliest`) through the same
  decoder, the textbook dispatching rule for deadlines (Liu and Layland 1973) and
  what a user without an optimiser would do.
- `Evaluator`: counts every full-solution evaluation, so GA, PSO and ACO can be
  held to the same budget.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planner.seq.evaluate import evaluate
from planner.seq.instance import SeqInstance

Routes = tuple[tuple[int, ...], ...]
Key = tuple[int, float]
Perm = Sequence[int] | np.ndarray


def decode(inst: SeqInstance, perm: Perm) -> Routes:
    """Routes from a permutation of `inst.tasks` (see the module docstring)."""
    m = inst.n_vehicles
    routes: list[list[int]] = [[] for _ in range(m)]
    at = [int(s) for s in inst.starts]
    depart = [max(float(inst.ready[v]), float(inst.earliest[at[v]])) + float(inst.service[at[v]])
              for v in range(m)]
    travel, earliest, latest, service = inst.travel, inst.earliest, inst.latest, inst.service
    for raw in perm:
        j = int(raw)
        best_v, best_arr = -1, np.inf
        for v in range(m):
            arr = depart[v] + float(travel[at[v], j])
            if arr <= latest[j] and arr < best_arr:
                best_v, best_arr = v, arr
        if best_v < 0:
            continue
        routes[best_v].append(j)
        at[best_v] = j
        depart[best_v] = max(best_arr, float(earliest[j])) + float(service[j])
    return tuple(tuple(r) for r in routes)


def edf_permutation(inst: SeqInstance) -> np.ndarray:
    """Tasks sorted by deadline, then by window opening, then by index."""
    tasks = np.asarray(inst.tasks, dtype=np.int64)
    order = np.lexsort((tasks, inst.earliest[tasks], inst.latest[tasks]))
    return tasks[order]


def edf_routes(inst: SeqInstance) -> Routes:
    """Earliest-deadline-first routes (the path planners' task order)."""
    return decode(inst, edf_permutation(inst))


class Evaluator:
    """Decode-and-evaluate with a counter; `key` is the solver's sort key (-served, cost)."""

    def __init__(self, inst: SeqInstance) -> None:
        self.inst = inst
        self.count = 0

    def __call__(self, perm: Perm) -> tuple[Key, Routes]:
        self.count += 1
        routes = decode(self.inst, perm)
        ev = evaluate(self.inst, routes)
        key: Key = (-ev.served if ev.feasible else 1, ev.cost)
        return key, routes


__all__ = ["Evaluator", "Key", "Routes", "decode", "edf_permutation", "edf_routes"]
