"""Stopping rules passed into the solver (as PyVRP's ``pyvrp.stop``).

A rule is called once per iteration with ``(iteration, elapsed_seconds, best)``
where ``best`` is the incumbent's sort key ``(-served, cost)``; it returns True
to stop.  Rules with memory (``NoImprovement``) are reset by ``reset()`` so a
rule object can be reused across solves.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np

__all__ = ["StoppingRule", "MaxRuntime", "MaxIterations", "NoImprovement", "FirstOf", "StopWhen",
           "StopFlag", "kernel_flag"]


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


class StopFlag:
    """Stop once ``flag[0]`` is non-zero, between iterations and inside the local search.

    `StopWhen` is seen only between iterations, and a run's first iteration comes after
    the local search of its warm start: seconds at 200 robots x 1,000 tasks, during
    which a hurried dispatcher run could not stop. The compiled descent reads this
    array between operator passes (`search.driver.descend`). It may live in shared
    memory (``np.frombuffer`` of a ``multiprocessing.RawArray``), set by another
    process: the dispatcher hurrying its planning worker."""

    def __init__(self, flag: np.ndarray | None = None) -> None:
        flag = np.zeros(1, dtype=np.uint8) if flag is None else flag
        if flag.dtype != np.uint8 or flag.shape != (1,):
            raise ValueError(f"StopFlag: needs a uint8 array of shape (1,), got {flag.dtype} "
                             f"{flag.shape}")
        self.flag = flag

    def set(self) -> None:
        self.flag[0] = 1

    def clear(self) -> None:
        self.flag[0] = 0

    def __call__(self, iteration: int, elapsed: float, best: tuple[int, float]) -> bool:
        return bool(self.flag[0])


def kernel_flag(rule: StoppingRule) -> np.ndarray | None:
    """The array of the first `StopFlag` in ``rule`` (itself or among `FirstOf`'s rules)."""
    if isinstance(rule, StopFlag):
        return rule.flag
    for sub in getattr(rule, "rules", ()) if isinstance(rule, FirstOf) else ():
        found = kernel_flag(sub)
        if found is not None:
            return found
    return None
