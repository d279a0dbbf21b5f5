"""Final orders leave memory; the archive still answers for them (issue 15)."""

from __future__ import annotations

from pathlib import Path

from dispatcher.core import CancelRequested, StatusQueried
from dispatcher.journal import Journal
from schemas.orders import (
    CancelAccepted,
    CancelRequest,
    OrderAccepted,
    OrderRejected,
    OrderState,
    OrderStatus,
    RejectCode,
)
from tests.dispatcher.harness import Harness, fast_fleet, order


def _cycle(h: Harness, oid: str) -> None:
    h.submit(order(oid, ("s01", 0, 900)))
    h._q += 1
    h.feed(CancelRequested(h.now, h._q, CancelRequest(order_id=oid).to_bytes()))


def _churn(h: Harness, n: int) -> None:
    for i in range(n):
        _cycle(h, f"o{i}")


def _reply(h: Harness) -> tuple[bool, bytes]:
    r = h.replies[h._q]
    return r.ok, r.payload


KEEP = 20  # the core's default is KEEP_FINAL (1,000); the rule is the same at any size


def _harness() -> Harness:
    h = Harness.make(fast_fleet(2))
    h.core.keep_final = KEEP
    return h


def test_the_book_keeps_open_orders_and_the_latest_final_ones() -> None:
    h = _harness()
    _churn(h, KEEP + 20)
    assert len(h.core.book) == KEEP
    assert "o0" not in h.core.book and f"o{KEEP + 19}" in h.core.book


def _archived_answers(h: Harness) -> None:
    """o0 left memory: a resubmission, a cancel and a status query are still answered."""
    again = h.submit(order("o0", ("s01", 0, 900)))
    assert isinstance(again, OrderAccepted) and again.duplicate
    assert again.state == OrderState.CANCELLED
    other = h.submit(order("o0", ("s02", 0, 900)))
    assert isinstance(other, OrderRejected) and other.code == RejectCode.DUPLICATE_ID
    h._q += 1
    h.feed(CancelRequested(h.now, h._q, CancelRequest(order_id="o0").to_bytes()))
    ok, data = _reply(h)
    assert ok and CancelAccepted.from_bytes(data).state == OrderState.CANCELLED
    h._q += 1
    h.feed(StatusQueried(h.now, h._q, "o0"))
    ok, data = _reply(h)
    assert ok and OrderStatus.from_bytes(data).state == OrderState.CANCELLED


def test_an_archived_order_is_still_answered_from_memory() -> None:
    h = _harness()
    _churn(h, KEEP + 10)
    _archived_answers(h)


def test_an_archived_order_is_answered_from_the_journal(tmp_path: Path) -> None:
    """With a journal the archive is the journal: nothing of the old order stays in memory."""
    from dispatcher.core import DispatcherCore
    from schemas.fleet import FleetClock
    from tests.dispatcher.harness import robot_starts, warehouse_roadmap

    j = Journal(tmp_path / "j.db")
    cfg = fast_fleet(2)
    rm = warehouse_roadmap(2)
    core = DispatcherCore(cfg, FleetClock(epoch=1e9, speed=cfg.speed), rm,
                          robot_starts(cfg, rm), archive=j, keep_final=KEEP)
    h = Harness(core, journal=j)
    _churn(h, KEEP + 10)
    _archived_answers(h)
    snap = j.load(keep_final=KEEP)
    assert len(snap.orders) == KEEP  # a restart loads the latest final ones only
    j.close()
