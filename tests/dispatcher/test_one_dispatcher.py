"""One dispatcher per fleet and per journal; statuses a client can ask for again."""

from __future__ import annotations

from pathlib import Path

import pytest

from dispatcher.core import StatusQueried
from dispatcher.fingerprint import differences, fingerprint
from dispatcher.journal import Journal, JournalError
from dispatcher.service import DispatcherOptions, open_journal
from schemas.orders import OrderAccepted, OrderRejected, OrderState, OrderStatus, OutcomeCode
from schemas.transport import SessionSettings
from tests.dispatcher.harness import Harness, fast_fleet, order


def test_a_journal_is_locked_by_the_dispatcher_that_opened_it(tmp_path: Path) -> None:
    """A second opener is refused with who holds it; after close() it opens again."""
    j = Journal(tmp_path / "j.db")
    with pytest.raises(JournalError, match="in use by another dispatcher"):
        Journal(tmp_path / "j.db")
    j.close()
    Journal(tmp_path / "j.db").close()


def _opts(tmp_path: Path, **cfg_changes: object) -> DispatcherOptions:
    cfg = fast_fleet(2).model_copy(update=cfg_changes)
    return DispatcherOptions(config=cfg, settings=SessionSettings(),
                             journal=str(tmp_path / "j.db"))


def test_a_journal_from_another_fleet_is_refused_naming_what_differs(tmp_path: Path) -> None:
    journal, _, fresh = open_journal(_opts(tmp_path), b'{"map": 1}')
    assert journal is not None and fresh
    journal.close()
    journal, _, _ = open_journal(_opts(tmp_path), b'{"map": 1}')  # same config: resumes
    assert journal is not None
    journal.close()
    with pytest.raises(JournalError, match="its map differ"):
        open_journal(_opts(tmp_path), b'{"map": 2}')
    three = fast_fleet(3).robots
    with pytest.raises(JournalError, match="robots"):
        open_journal(_opts(tmp_path, robots=three), b'{"map": 1}')


def test_fingerprint_ignores_the_map_stamp() -> None:
    cfg = fast_fleet(2)
    a = fingerprint(cfg, b'{"stamp": 1.0, "name": "m"}')
    b = fingerprint(cfg, b'{"stamp": 99.0, "name": "m"}')
    assert differences(a, b) == []


def test_a_journal_from_before_the_curve_limits_still_matches() -> None:
    """The robots' digest of a fleet at the default max_curvature and max_lateral_accel is
    the one journals stored before those fields existed; changing either is a change."""
    import hashlib
    import json

    cfg = fast_fleet(2)
    before = [r.model_dump(mode="json", include={"robot_id", "footprint", "kinematics"})
              for r in cfg.robots]
    for r in before:
        for name in ("max_curvature", "max_lateral_accel"):
            del r["kinematics"][name]
    digest = hashlib.sha256(json.dumps(before, sort_keys=True).encode()).hexdigest()[:16]
    assert fingerprint(cfg, b"{}")["robots"] == digest
    kin = cfg.robots[0].kinematics.model_copy(update={"max_curvature": 1.0})
    bent = cfg.model_copy(update={"robots": [cfg.robots[0].model_copy(
        update={"kinematics": kin}), *cfg.robots[1:]]})
    assert differences(fingerprint(cfg, b"{}"), fingerprint(bent, b"{}")) == ["robots"]


def test_status_can_be_asked_for() -> None:
    """A get on orders/<id>/status answers the current status, or unknown_order."""
    h = Harness.make(fast_fleet(2))
    h.submit(order("o1", ("s01", 0, 300)))
    h._q += 1
    h.feed(StatusQueried(h.now, h._q, "o1"))
    reply = h.replies[h._q]
    assert reply.ok and OrderStatus.from_bytes(reply.payload).state == OrderState.ACCEPTED
    h._q += 1
    h.feed(StatusQueried(h.now, h._q, "nope"))
    assert OrderRejected.from_bytes(h.replies[h._q].payload).code == "unknown_order"
    h._q += 1
    h.feed(StatusQueried(h.now, h._q, None))
    assert not h.replies[h._q].ok


def test_every_status_can_be_republished() -> None:
    """At start and on reconnect the service puts open orders' and recent final statuses."""
    h = Harness.make(fast_fleet(2))
    h.submit(order("open", ("s01", 0, 300)))
    h.submit(order("gone", ("s01", 0, 10)))
    h.tick(11.0)  # no robot: 'gone' fails
    got = {s.order_id: s.state for s in h.core.statuses(h.now)}
    assert got == {"open": OrderState.ACCEPTED, "gone": OrderState.FAILED}


def test_a_duplicate_submission_says_the_orders_state() -> None:
    h = Harness.make(fast_fleet(2))
    o = order("o1", ("s01", 0, 10))
    h.submit(o)
    h.tick(11.0)
    again = h.submit(o)
    assert isinstance(again, OrderAccepted) and again.duplicate
    assert again.state == OrderState.FAILED


def test_a_resumed_task_at_a_station_no_longer_on_the_map_fails_with_a_reason(
        tmp_path: Path) -> None:
    """Instead of failing every planning round for the whole fleet."""
    j = Journal(tmp_path / "j.db")
    h = Harness.make(fast_fleet(2), journal=j)
    h.submit(order("o1", ("s01", 0, 300), ("s02", 0, 300)))
    snap = j.load()
    j.close()
    snap.orders[0].tasks["t0"].station = "s99"  # as if the map changed under the journal
    h2 = Harness.make(fast_fleet(2), snapshot=snap, now=1.0)
    h2.tick(0.2)
    t0 = next(t for t in h2.last_status("o1").tasks if t.task_id == "t0")
    assert t0.state == "unserved" and t0.code == OutcomeCode.UNREACHABLE
    assert "s99" in (t0.reason or "")
