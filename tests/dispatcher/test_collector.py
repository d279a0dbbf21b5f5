"""The loop's full garbage collections: on its schedule, never CPython's."""

from __future__ import annotations

import gc

from dispatcher.collector import NEVER, Collector


class _Cycle:
    def __init__(self) -> None:
        self.me = self


def test_full_collections_run_when_due_and_only_then() -> None:
    """Started, CPython runs no full collection by itself: old cyclic garbage stays until
    the collector's run is due, which frees it; stopped, the thresholds are as they were."""
    before = gc.get_threshold()
    c = Collector(every_s=60.0)
    c.start()
    try:
        assert gc.get_threshold()[2] == NEVER
        t0 = c._next - 60.0
        keep = [_Cycle() for _ in range(1000)]
        gc.collect(1)  # they survive the young generations: old now
        del keep
        gc.collect(1)  # what the young generations' automatic runs do: not enough for old
        held = sum(isinstance(o, _Cycle) for o in gc.get_objects())
        assert held >= 1000
        assert c.maybe(t0 + 30.0) is False and c.runs == 0
        assert c.maybe(t0 + 61.0) is True and c.runs == 1
        assert sum(isinstance(o, _Cycle) for o in gc.get_objects()) < held
        assert c.maybe(t0 + 62.0) is False  # the next one is 60 s on
    finally:
        c.stop()
    assert gc.get_threshold() == before
