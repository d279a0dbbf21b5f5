"""Ant colony optimisation for SeqInstance (paper sec. II.B, eqs. 5-7).

Placeholder implementation while the full solver lands: a greedy earliest-start
construction. The signature and result types are the stable API.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from planner.seq.evaluate import to_solution
from planner.seq.instance import SeqInstance, SeqSolution
from planner.seq.stop import StoppingRule
from schemas.config import AcoConfig

__all__ = ["IterationInfo", "SeqResult", "solve"]


@dataclass(frozen=True)
class IterationInfo:
    iteration: int
    seconds: float
    best: SeqSolution


@dataclass(frozen=True)
class SeqResult:
    best: SeqSolution
    history: tuple[
        tuple[int, float, int, float], ...
    ]  # (iteration, seconds, served, cost) on improvement
    iterations: int
    seconds: float


def solve(
    inst: SeqInstance,
    stop: StoppingRule,
    rng: np.random.Generator | int,
    params: AcoConfig | None = None,
    warm_start: Sequence[Sequence[int]] | None = None,
    on_iteration: Callable[[IterationInfo], None] | None = None,
) -> SeqResult:
    """Best routes found before ``stop`` says so; lexicographic (served, cost)."""
    t0 = time.perf_counter()
    routes: list[list[int]] = [[] for _ in range(inst.n_vehicles)]
    left = set(int(t) for t in inst.tasks)
    for v in range(inst.n_vehicles):
        cur = int(inst.starts[v])
        t = max(float(inst.ready[v]), float(inst.earliest[cur])) + float(inst.service[cur])
        while True:
            best_j, best_t = -1, np.inf
            for j in sorted(left):
                a = t + inst.travel[cur, j]
                if a <= inst.latest[j] and max(a, inst.earliest[j]) < best_t:
                    best_j, best_t = j, max(a, inst.earliest[j])
            if best_j < 0:
                break
            routes[v].append(best_j)
            left.discard(best_j)
            t = best_t + float(inst.service[best_j])
            cur = best_j
    sol = to_solution(inst, routes)
    secs = time.perf_counter() - t0
    return SeqResult(
        best=sol, history=((0, secs, sol.served, sol.cost),), iterations=1, seconds=secs
    )
