"""The etcd journal's replica answers as the SQLite journal does for the same writes."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from dispatcher.core import CancelRequested
from dispatcher.intake import content_digest
from dispatcher.journal import Journal, JournalOp, SaveEvent, SaveOrder, SaveOrderState
from dispatcher.journal_codec import op_from_json, op_to_json
from dispatcher.journal_state import PRUNE_SLACK, JournalState
from dispatcher.orders import OrderRecord
from schemas.orders import OrderState
from schemas.robot import EventKind
from tests.dispatcher.harness import Harness, fast_fleet, order


class Recorder:
    """A journal stand-in for the harness that keeps each batch the core wrote."""

    def __init__(self) -> None:
        self.batches: list[list[JournalOp]] = []

    def write(self, ops: Iterable[JournalOp]) -> int:
        self.batches.append(list(ops))
        return len(self.batches[-1])

    def lookup(self, order_id: str) -> None:
        return None

    def add(self, order: object) -> None:
        pass


def core_batches() -> list[list[JournalOp]]:
    """What a core writes for two orders planned, a task done, a cancel."""
    rec = Recorder()
    h = Harness.make(fast_fleet(2), journal=rec)  # type: ignore[arg-type]
    rec.write(h.core.initial_ops())
    h.all_alive()
    h.submit(order("o1", ("s01", 0, 300), ("s16", 0, 300)))
    h.submit(order("o2", ("s05", 0, 300)))
    h.submit(order("o3", ("s07", 0, 300)))
    h.tick(0.2)
    rid = next(t.robot_id for t in h.last_status("o1").tasks if t.task_id == "t0")
    assert rid is not None
    h.now = 30.0
    h.event(rid, EventKind.TASK_ARRIVED, "o1", "t0")
    h.event(rid, EventKind.TASK_DONE, "o1", "t0")
    h.feed(CancelRequested(h.now, 99, b'{"order_id": "o3"}'))
    h.tick(0.2)
    return rec.batches


def test_the_replica_loads_what_sqlite_loads(tmp_path: Path) -> None:
    """Same batches into SQLite and the replica: the same snapshot, lookups, done counts."""
    batches = core_batches()
    sql = Journal(tmp_path / "j.db")
    state = JournalState()
    for b in batches:
        sql.write(b)
        state.apply(b)
    a, b = sql.load(), state.load()
    assert [o.order_id for o in a.orders] == ["o1", "o2", "o3"]
    assert a.orders == b.orders and a.plans == b.plans and a.meta == b.meta
    assert (a.max_revision, a.done_events) == (b.max_revision, b.done_events)
    assert a.plans and a.done_events == 1
    assert [o.state for o in a.orders][2] == OrderState.CANCELLED
    for oid in ("o1", "o2", "o3", "nope"):
        assert sql.lookup(oid) == state.lookup(oid)
    assert sql.done_counts() == state.done_counts() == {("o1", "t0"): 1}
    assert sql.load(keep_final=0).orders == state.load(keep_final=0).orders
    sql.close()


def test_ops_and_snapshots_round_trip_exactly() -> None:
    """Every op survives its JSON; a dumped state restores to the same answers."""
    batches = core_batches()
    state = JournalState()
    for b in batches:
        for op in b:
            assert op_from_json(op_to_json(op)) == op or isinstance(op, SaveOrder)
        state.apply(op_from_json(op_to_json(op)) for op in b)
    direct = JournalState()
    for b in batches:
        direct.apply(b)
    assert state.load() == direct.load()
    again = JournalState.restore(state.dump())
    assert again.load() == state.load() and again.done_counts() == state.done_counts()
    assert again.lookup("o3") == state.lookup("o3")


def _final(oid: str, seq: int) -> SaveOrder:
    return SaveOrder(OrderRecord(oid, b"{}", f"key-{oid}", float(seq), 0,
                                 OrderState.COMPLETED))


def test_final_orders_past_the_limit_shrink_to_archive_entries() -> None:
    """The replica stays bounded: old final orders keep only what a lookup needs, and the
    archive forgets the oldest past its cap."""
    state = JournalState(keep_whole=10, archive_cap=50)
    for i in range(200):
        state.apply([_final(f"o{i}", i), SaveEvent("r1", "task_done", f"o{i}", "t0", float(i)),
                     SaveOrderState(f"o{i}", OrderState.COMPLETED)])
    assert len(state.orders) <= 10 + PRUNE_SLACK and len(state.archive) <= 50
    assert len(state.events) == len(state.orders)
    assert state.done_total == 200  # the count survives the pruning
    kept = state.lookup("o199")
    assert kept is not None and kept.content_key == "key-o199"
    archived = state.lookup(next(iter(state.archive)))
    assert archived is not None and archived.content_key.startswith("sha256:")
    assert archived.content_key == content_digest(f"key-{archived.order_id}")
    assert state.lookup("o0") is None  # past the cap
    assert [o.order_id for o in state.load(keep_final=3).orders] == ["o197", "o198", "o199"]
