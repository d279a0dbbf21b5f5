"""When the dispatcher's loop pays for Python's full garbage collections: on a schedule.

A full (generation 2) collection walks every live object: the order book, plans,
tracks. At 200 robots with 1,000 open orders each took 100 ms on average and up to
180 ms, 83 of them in 150 s (benchmarks/fleet_load.py, timed with `gc.callbacks`),
and whichever query was waiting waited that long too: they were the slowest replies.
CPython starts one whenever enough survivors pile up, i.e. all the time under load.

So the loop turns automatic full collections off and runs one itself every
`FULL_EVERY_S`: one pause every few minutes instead of one every two seconds, and
cyclic garbage (rare here: records and messages are freed by reference counting)
waits at most that long. The young generations stay automatic: they scan only new
objects (0.2 ms on average there).
"""

from __future__ import annotations

import gc
import time

FULL_EVERY_S = 300.0
NEVER = 1 << 30  # a generation-2 threshold no count reaches


class Collector:
    """Full collections every `every_s` wall seconds, run by whoever calls `maybe`."""

    def __init__(self, every_s: float = FULL_EVERY_S) -> None:
        self.every_s = every_s
        self.runs = 0
        self.longest_s = 0.0
        self._next = time.monotonic() + every_s
        self._before: tuple[int, int, int] | None = None

    def start(self) -> None:
        """Freeze what exists (startup objects never die) and stop automatic full runs."""
        gc.freeze()
        self._before = gc.get_threshold()
        gen0, gen1, _ = self._before
        gc.set_threshold(gen0, gen1, NEVER)

    def maybe(self, now: float | None = None) -> bool:
        """Run a full collection if one is due; True when it ran."""
        now = time.monotonic() if now is None else now
        if now < self._next:
            return False
        t0 = time.perf_counter()
        gc.collect()
        self.longest_s = max(self.longest_s, time.perf_counter() - t0)
        self.runs += 1
        self._next = now + self.every_s
        return True

    def stop(self) -> None:
        """Automatic collections as they were (a process that goes on, e.g. a test)."""
        if self._before is not None:
            gc.set_threshold(*self._before)
            gc.unfreeze()
            self._before = None


__all__ = ["FULL_EVERY_S", "Collector"]
