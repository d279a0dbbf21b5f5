"""Particle swarm optimisation of the task order with random keys (Kennedy and Eberhart 1995;
random-key encoding of Bean 1994).

A particle is a vector of keys in [0, 1]^n; sorting the keys gives a permutation of
`inst.tasks`, decoded and scored by the same evaluation as the ACO and GA. The
update is the standard inertia-weight form (Shi and Eberhart 1998) with Clerc's
constriction-equivalent constants w = 0.7298, c1 = c2 = 1.49618 and a velocity clamp.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from planner.baselines.ga import HistoryPoint, OrderResult
from planner.baselines.sequencing import Evaluator
from planner.seq.instance import SeqInstance
from planner.seq.stop import StoppingRule


@dataclass(frozen=True)
class PsoParams:
    particles: int = 20
    inertia: float = 0.7298
    cognitive: float = 1.49618
    social: float = 1.49618
    v_max: float = 0.25  # keys live in [0, 1]

    def __post_init__(self) -> None:
        if self.particles < 1:
            raise ValueError(f"particles must be >= 1 (got {self.particles})")
        for name in ("inertia", "cognitive", "social", "v_max"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0 (got {v})")


def keys_to_perm(tasks: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """Random-key decoding: tasks in increasing key order (stable, so ties are deterministic)."""
    return tasks[np.argsort(keys, kind="stable")]


def solve_pso(
    inst: SeqInstance,
    max_evaluations: int,
    rng: np.random.Generator,
    params: PsoParams | None = None,
    stop: StoppingRule | None = None,
    on_iteration: Callable[[HistoryPoint], None] | None = None,
) -> OrderResult:
    """Best routes found within `max_evaluations` decoded solutions."""
    if max_evaluations < 1:
        raise ValueError(f"max_evaluations must be >= 1 (got {max_evaluations})")
    prm = params or PsoParams()
    t0 = time.perf_counter()
    ev = Evaluator(inst)
    tasks = np.asarray(inst.tasks, dtype=np.int64)
    n = len(tasks)
    k = min(prm.particles, max_evaluations)
    x = rng.random((k, n))
    v = rng.uniform(-prm.v_max, prm.v_max, (k, n))
    scored = [ev(keys_to_perm(tasks, x[i])) for i in range(k)]
    pkey = [s[0] for s in scored]
    pbest = x.copy()
    g = min(range(k), key=lambda i: pkey[i])
    gkey, groutes, gbest = pkey[g], scored[g][1], x[g].copy()
    history = [HistoryPoint(0, ev.count, gkey, groutes)]
    if on_iteration:
        on_iteration(history[-1])
    it = 0
    while ev.count < max_evaluations:
        it += 1
        r1, r2 = rng.random((k, n)), rng.random((k, n))
        v = prm.inertia * v + prm.cognitive * r1 * (pbest - x) + prm.social * r2 * (gbest - x)
        np.clip(v, -prm.v_max, prm.v_max, out=v)
        x = np.clip(x + v, 0.0, 1.0)
        for i in range(k):
            if ev.count >= max_evaluations:
                break
            key, routes = ev(keys_to_perm(tasks, x[i]))
            if key < pkey[i]:
                pkey[i], pbest[i] = key, x[i].copy()
            if key < gkey:
                gkey, groutes, gbest = key, routes, x[i].copy()
        history.append(HistoryPoint(it, ev.count, gkey, groutes))
        if on_iteration:
            on_iteration(history[-1])
        if stop is not None and stop(it, time.perf_counter() - t0, gkey):
            break
    return OrderResult(groutes, gkey, ev.count, it, time.perf_counter() - t0, history)


__all__ = ["PsoParams", "keys_to_perm", "solve_pso"]
