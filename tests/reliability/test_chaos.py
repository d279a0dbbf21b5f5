"""Chaos end to end: the router killed 3 times, an agent frozen 4 s and the dispatcher killed
while orders stream in; every accepted order completes and no task is served twice."""

from __future__ import annotations

from pathlib import Path

import pytest

from benchmarks.chaos import run

pytestmark = pytest.mark.e2e


def test_chaos_every_order_completes_and_nothing_is_done_twice(tmp_path: Path) -> None:
    """Counted from the agents' own logs (what the robots did), the MCAP's task_done events
    and the dispatcher's final statuses. benchmarks/chaos.py runs ten such seeds."""
    res = run(seed=11, out=tmp_path, n_orders=8, span_s=18.0)
    print(res)
    assert res.accepted == res.orders
    assert res.completed == res.accepted and res.stuck == 0 and res.other_final == 0
    assert res.done_twice == 0 and res.done_twice_in_log == 0
