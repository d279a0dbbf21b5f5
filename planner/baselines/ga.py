"""Genetic algorithm for the task order (Holland 1975; OX of Davis 1985).

Permutation encoding of `inst.tasks`, decoded by `sequencing.decode` and scored by
the same evaluation (most tasks served in their windows, then least F) as the ACO.
Tournament selection, order crossover (OX), swap or inversion mutation, elitism.
Runs until `max_evaluations` full solutions have been evaluated (the budget shared
with PSO and ACO) or the stopping rule fires after a generation.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from planner.baselines.sequencing import Evaluator, Key, Routes
from planner.seq.instance import SeqInstance
from planner.seq.stop import StoppingRule


@dataclass(frozen=True)
class GaParams:
    population: int = 20
    tournament: int = 3
    crossover_rate: float = 0.9
    mutation_rate: float = 0.3
    elite: int = 2

    def __post_init__(self) -> None:
        if self.population < 2:
            raise ValueError(f"population must be >= 2 (got {self.population})")
        if not 1 <= self.tournament <= self.population:
            raise ValueError(f"tournament must lie in 1..population (got {self.tournament})")
        if not 0 <= self.elite < self.population:
            raise ValueError(f"elite must lie in 0..population-1 (got {self.elite})")
        for name in ("crossover_rate", "mutation_rate"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must lie in [0, 1] (got {v})")


@dataclass(frozen=True)
class HistoryPoint:
    """The incumbent after an iteration (a generation, or a swarm step)."""

    iteration: int
    evaluations: int
    key: Key
    routes: Routes


@dataclass(frozen=True)
class OrderResult:
    """Best task order a sequencing baseline found, and how it got there."""

    routes: Routes
    key: Key
    evaluations: int
    iterations: int
    seconds: float
    history: list[HistoryPoint] = field(default_factory=list)


def order_crossover(a: np.ndarray, b: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """OX: copy a random slice of `a`, fill the rest in `b`'s order after the slice."""
    n = len(a)
    if n < 2:
        return a.copy()
    i, j = sorted(rng.choice(n + 1, size=2, replace=False))
    child = np.full(n, -1, dtype=a.dtype)
    child[i:j] = a[i:j]
    taken = set(a[i:j].tolist())
    fill = [x for x in np.roll(b, -j).tolist() if x not in taken]
    pos = [(j + k) % n for k in range(n - (j - i))]
    child[pos] = fill
    return child


def mutate(p: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Swap two tasks or invert a slice, with equal probability."""
    q = p.copy()
    n = len(q)
    if n < 2:
        return q
    i, j = sorted(rng.choice(n, size=2, replace=False))
    if rng.random() < 0.5:
        q[i], q[j] = q[j], q[i]
    else:
        q[i: j + 1] = q[i: j + 1][::-1]
    return q


def _tournament(pop: list[np.ndarray], keys: list[Key], size: int,
                rng: np.random.Generator) -> np.ndarray:
    cand = rng.choice(len(pop), size=size, replace=False)
    return pop[min(cand.tolist(), key=lambda k: keys[k])]


def solve_ga(
    inst: SeqInstance,
    max_evaluations: int,
    rng: np.random.Generator,
    params: GaParams | None = None,
    stop: StoppingRule | None = None,
    on_iteration: Callable[[HistoryPoint], None] | None = None,
) -> OrderResult:
    """Best routes found within `max_evaluations` decoded solutions."""
    if max_evaluations < 1:
        raise ValueError(f"max_evaluations must be >= 1 (got {max_evaluations})")
    prm = params or GaParams()
    t0 = time.perf_counter()
    ev = Evaluator(inst)
    tasks = np.asarray(inst.tasks, dtype=np.int64)
    size = min(prm.population, max_evaluations)
    pop = [rng.permutation(tasks) for _ in range(size)]
    scored = [ev(p) for p in pop]
    keys = [s[0] for s in scored]
    b = min(range(size), key=lambda k: keys[k])
    best_key, best_routes = keys[b], scored[b][1]
    history = [HistoryPoint(0, ev.count, best_key, best_routes)]
    if on_iteration:
        on_iteration(history[-1])
    it = 0
    while ev.count < max_evaluations:
        it += 1
        order = sorted(range(size), key=lambda k: keys[k])
        new_pop = [pop[k] for k in order[: prm.elite]]
        new_keys = [keys[k] for k in order[: prm.elite]]

        while len(new_pop) < size and ev.count < max_evaluations:
            a, c = _tournament(pop, keys, prm.tournament, rng), \
                _tournament(pop, keys, prm.tournament, rng)
            child = order_crossover(a, c, rng) if rng.random() < prm.crossover_rate else a.copy()
            if rng.random() < prm.mutation_rate:
                child = mutate(child, rng)
            key, routes = ev(child)
            new_pop.append(child)
            new_keys.append(key)
            if key < best_key:
                best_key, best_routes = key, routes
        pop, keys, size = new_pop, new_keys, len(new_pop)
        history.append(HistoryPoint(it, ev.count, best_key, best_routes))
        if on_iteration:
            on_iteration(history[-1])
        if stop is not None and stop(it, time.perf_counter() - t0, best_key):
            break
    return OrderResult(best_routes, best_key, ev.count, it, time.perf_counter() - t0, history)


__all__ = ["GaParams", "HistoryPoint", "OrderResult", "mutate", "order_crossover", "solve_ga"]
