"""Stopping rules passed into the solver (as PyVRP's ``pyvrp.stop``).

A rule is called once per iteration with ``(iteration, elapsed_seconds, best)``
where ``best`` is the incumbent's sort key ``(-served, cost)``; it returns True
to stop.  Rules with memory (``NoImprovement``) are reset by ``reset()`` so a
rule object can be reused across solves.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

__all__ = ["StoppingRule", "MaxRuntime", "MaxIterations", "NoImprovement", "FirstOf", "StopWhen"]


class StoppingRule(Protocol):
    def __call__(self, iteration: int, elapsed: float, best: tuple[int, float]) -> bool: ...


class MaxRuntime:
    """Stop once ``seconds`` of wall time have elapsed."""

    def __init__(self, seconds: float) -> None:
        if not seconds >= 0:
            raise ValueError(f"MaxRuntime: seconds must be >= 0, got {seconds}")
        self.seconds = float(seconds)

    def __call__(self, iteration: int, elapsed: float, best: tuple[int, float]) -> bool:
        return elapsed >= self.seconds


class MaxIterations:
    """Stop after ``n`` iterations (the deterministic rule: same seed, same answer)."""

    def __init__(self, n: int) -> None:
        if n < 0:
            raise ValueError(f"MaxIterations: n must be >= 0, got {n}")
        self.n = int(n)

    def __call__(self, iteration: int, elapsed: float, best: tuple[int, float]) -> bool:
        return iteration >= self.n


class NoImprovement:
    """Stop after ``n`` consecutive iterations without a better incumbent."""

    def __init__(self, n: int) -> None:
        if n < 0:
            raise ValueError(f"NoImprovement: n must be >= 0, got {n}")
        self.n = int(n)
        self.reset()

    def reset(self) -> None:
        self._best: tuple[int, float] | None = None
        self._since = 0

    def __call__(self, iteration: int, elapsed: float, best: tuple[int, float]) -> bool:
        if iteration == 0:
            self.reset()
        if self._best is None or best < self._best:
            self._best = best
            self._since = 0
        else:
            self._since += 1
        return self._since >= self.n


class FirstOf:
    """Stop when any of the rules says so (all are called, so each keeps its state)."""

    def __init__(self, *rules: StoppingRule) -> None:
        if not rules:
            raise ValueError("FirstOf: needs at least one rule")
        self.rules = rules

    def __call__(self, iteration: int, elapsed: float, best: tuple[int, float]) -> bool:
        hits = [rule(iteration, elapsed, best) for rule in self.rules]
        return any(hits)


class StopWhen:
    """Stop once ``flag()`` is true: lets another party cut a run short (the dispatcher
    hurries a run when an order arrives during it)."""

    def __init__(self, flag: Callable[[], bool]) -> None:
        self.flag = flag

    def __call__(self, iteration: int, elapsed: float, best: tuple[int, float]) -> bool:
        return bool(self.flag())
