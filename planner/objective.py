"""F of eq. (8) with normalised terms, and its mapping onto the sequencing instance.

    F = w1 * f1 / L0 + w2 * f2 / T0 + w3 * f3 / K0 + w4 * f4 / A0

The normalisers come from a reference plan fixed by the problem alone (not by any
solution), so a weight means the same thing for every candidate plan: each task is
reached by its cheapest incoming leg from any robot start or other task (the
nearest-neighbour lower bound every served task must pay at least once).

- L0: sum over tasks of the shortest incoming leg length (m), at least 1 m.
- T0: the makespan if every task were done as early as possible:
  max over tasks of (max(earliest possible arrival, earliest) + service) - start,
  at least 1 s.
- K0: sum of the turn counts (f3) of those reference legs, at least 1.
- A0: sum of their eq. (4) values (f4), at least pi/4 rad.

On the sequencing instance the additive arc cost is the leg-internal part
w1 * len/L0 + w3 * turns/K0 + w4 * f4/A0 (the turn a robot makes at a task
station between two legs is left to `evaluate_F`, which scores the final paths),
and the makespan term becomes `makespan_weight = w2 / T0`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from planner.metrics import FleetMetrics
from schemas.config import ObjectiveWeights


@dataclass(frozen=True)
class Normalisers:
    """Scales of f1..f4 for one problem (see the module docstring)."""

    length: float  # L0, m
    makespan: float  # T0, s
    turns: float  # K0
    smoothness: float  # A0, rad

    def __post_init__(self) -> None:
        for name in ("length", "makespan", "turns", "smoothness"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"Normalisers.{name}: must be finite and > 0 (got {v!r})")


def reference_normalisers(length: np.ndarray, turns: np.ndarray, f4: np.ndarray,
                          first_done: np.ndarray, start: float,
                          task_cols: np.ndarray) -> Normalisers:
    """Normalisers from leg tables: cheapest incoming leg of every task.

    `length`, `turns`, `f4` are (n, n) leg tables (inf length = unreachable),
    `task_cols` the task endpoint indices, `first_done` the earliest completion
    time of each task (inf when unreachable).
    """
    L = K = A = 0.0
    for j in task_cols:
        col = length[:, j].copy()
        col[j] = np.inf  # a task does not reach itself
        i = int(np.argmin(col))
        if np.isfinite(col[i]):
            L += float(col[i])
            K += float(turns[i, j])
            A += float(f4[i, j])
    done = first_done[np.isfinite(first_done)]
    T = float(done.max()) - start if len(done) else 0.0
    return Normalisers(max(L, 1.0), max(T, 1.0), max(K, 1.0), max(A, math.pi / 4))


def arc_cost(length: np.ndarray, turns: np.ndarray, f4: np.ndarray,
             w: ObjectiveWeights, norm: Normalisers) -> np.ndarray:
    """Additive arc cost of the sequencing instance (inf where a leg does not exist)."""
    with np.errstate(invalid="ignore"):
        c = (w.w1 * length / norm.length + w.w3 * turns / norm.turns
             + w.w4 * f4 / norm.smoothness)
    return np.where(np.isfinite(length), c, np.inf)


def makespan_weight(w: ObjectiveWeights, norm: Normalisers) -> float:
    return w.w2 / norm.makespan


def objective_F(m: FleetMetrics, w: ObjectiveWeights, norm: Normalisers) -> float:
    """Eq. (8) on measured fleet metrics (planner.metrics.fleet_metrics)."""
    return (w.w1 * m.length / norm.length + w.w2 * m.makespan / norm.makespan
            + w.w3 * m.turns / norm.turns + w.w4 * m.f4 / norm.smoothness)


class _Scored(Protocol):
    @property
    def metrics(self) -> FleetMetrics: ...
    @property
    def weights(self) -> ObjectiveWeights: ...
    @property
    def normalisers(self) -> Normalisers: ...


def evaluate_F(result: _Scored) -> float:
    """F of a plan result, from the metrics of its final expanded paths."""
    return objective_F(result.metrics, result.weights, result.normalisers)


__all__ = [
    "Normalisers", "arc_cost", "evaluate_F", "makespan_weight", "objective_F",
    "reference_normalisers",
]
