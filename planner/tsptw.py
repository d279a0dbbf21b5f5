"""TSPTW in the López-Ibáñez / Dumas matrix format, solved by the sequencing core.

Format (../shared/benchmarks/tsptw/SOURCES.md): first number n (nodes including
the depot 0), then the n x n travel matrix (already including the service time
at the row's node; rows may wrap, so it is read as a stream of numbers), then n
lines "earliest latest".  Lines starting with '#' are comments.  Objective: the
sum of the arcs of the closed tour 0 -> ... -> 0; waiting is free; the return
to the depot is checked against the depot's window.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from planner.errors import ProblemError
from planner.seq.aco import solve
from planner.seq.evaluate import evaluate
from planner.seq.instance import SeqInstance
from planner.seq.stop import FirstOf, MaxIterations, MaxRuntime
from schemas.config import AcoConfig

__all__ = ["TsptwInstance", "read_tsptw", "to_seq", "solve_tsptw_file", "tour_cost"]


@dataclass(frozen=True)
class TsptwInstance:
    name: str
    dist: np.ndarray  # (n, n), service included
    earliest: np.ndarray
    latest: np.ndarray

    @property
    def n(self) -> int:
        return int(self.dist.shape[0])


def read_tsptw(path: str | Path) -> TsptwInstance:
    """Parse a López-Ibáñez-format file; ProblemError names the line at fault."""
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ProblemError(f"{path}: cannot read ({exc})") from exc
    nums: list[tuple[float, int]] = []  # (value, line number)
    for lineno, line in enumerate(text.splitlines(), start=1):
        body = line.split("#", 1)[0]
        for tok in body.split():
            try:
                nums.append((float(tok), lineno))
            except ValueError:
                raise ProblemError(f"{path}:{lineno}: not a number: {tok!r}") from None
    if not nums:
        raise ProblemError(f"{path}: empty file, expected the node count n")
    n_f, line0 = nums[0]
    if n_f != int(n_f) or n_f < 2:
        raise ProblemError(f"{path}:{line0}: node count must be an integer >= 2, got {n_f:g}")
    n = int(n_f)
    need = 1 + n * n + 2 * n
    if len(nums) < need:
        last = nums[-1][1]
        part = "matrix" if len(nums) < 1 + n * n else "time windows"
        raise ProblemError(
            f"{path}:{last}: file ends early in the {part}: expected {need} numbers for n={n}, "
            f"got {len(nums)}"
        )
    if len(nums) > need:
        raise ProblemError(
            f"{path}:{nums[need][1]}: unexpected extra number {nums[need][0]:g} after the "
            f"{n} time windows"
        )
    vals = np.array([v for v, _ in nums], dtype=float)
    dist = vals[1 : 1 + n * n].reshape(n, n)
    tw = vals[1 + n * n :].reshape(n, 2)
    if np.any(dist < 0):
        k = int(np.argmax((dist < 0).ravel()))
        raise ProblemError(f"{path}:{nums[1 + k][1]}: negative travel time {dist.flat[k]:g}")
    bad = np.nonzero(tw[:, 0] > tw[:, 1])[0]
    if bad.size:
        i = int(bad[0])
        raise ProblemError(
            f"{path}:{nums[1 + n * n + 2 * i][1]}: node {i} window earliest {tw[i, 0]:g} > "
            f"latest {tw[i, 1]:g}"
        )
    return TsptwInstance(
        name=path.name, dist=dist, earliest=tw[:, 0].copy(), latest=tw[:, 1].copy()
    )


def to_seq(inst: TsptwInstance) -> SeqInstance:
    """One vehicle from the depot at its window open, back to the depot; tasks 1..n-1."""
    n = inst.n
    return SeqInstance(
        travel=inst.dist,
        cost=inst.dist,
        earliest=inst.earliest,
        latest=inst.latest,
        service=np.zeros(n),
        starts=np.array([0]),
        ready=np.array([inst.earliest[0]]),
        ends=np.array([0]),
        tasks=np.arange(1, n),
    )


def tour_cost(inst: TsptwInstance, tour: list[int]) -> tuple[float, bool]:
    """(cost, feasible) of a tour starting with 0 (López-Ibáñez check_solution rules)."""
    t = float(inst.earliest[0])
    cost = 0.0
    ok = sorted(tour) == list(range(inst.n)) and tour[0] == 0
    seq = list(tour) + [0]
    for a, b in zip(seq[:-1], seq[1:], strict=True):
        cost += float(inst.dist[a, b])
        t = t + float(inst.dist[a, b])
        if t > inst.latest[b] + 1e-9:
            ok = False
        t = max(t, float(inst.earliest[b]))
    return cost, ok


def solve_tsptw_file(
    path: str | Path, seed: int = 0, time_limit: float = 2.0, params: AcoConfig | None = None
) -> dict[str, Any]:
    """Read and solve; returns {"cost", "tour" (starting with 0), "feasible", "seconds"}."""
    t0 = time.perf_counter()
    inst = read_tsptw(path)
    seq = to_seq(inst)
    params = params or AcoConfig()
    stop = FirstOf(MaxRuntime(time_limit), MaxIterations(params.max_iterations))
    res = solve(seq, stop, seed, params)
    route = list(res.best.routes[0])
    tour = [0] + route
    ev = evaluate(seq, res.best.routes)
    feasible = bool(ev.feasible and not res.best.unserved)
    return {
        "cost": float(ev.arc_cost),
        "tour": tour,
        "feasible": feasible,
        "seconds": time.perf_counter() - t0,
    }
