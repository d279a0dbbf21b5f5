"""What a journal holds, folded in memory from its writes: the etcd journal's replica.

The leader folds each batch once etcd has committed it, a standby each batch it reads
from the log; both answer `load`, `lookup` and `done_counts` as the SQLite journal
would for the same writes (tests/ha/test_journal_state.py holds them to that).

Unlike a SQLite file it must stay small: it is copied whole into every etcd snapshot.
Final orders past `keep_whole` (the oldest by acceptance) are cut down to what an
archived order needs (`ArchivedOrder`, its content as a digest) and their tasks and
events dropped; past `archive_cap` such entries the oldest are forgotten, as the
journal-less dispatcher's index forgets them (a reused id is then taken as new).
"""

from __future__ import annotations

import json
import zlib
from collections import OrderedDict
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from dispatcher.archive import KEEP_FINAL, MEMORY_INDEX, ArchivedOrder
from dispatcher.intake import content_digest
from dispatcher.journal import (
    JournalError,
    JournalOp,
    SaveEvent,
    SaveMeta,
    SaveOrder,
    SaveOrderState,
    SavePlan,
    SaveTask,
    Snapshot,
)
from dispatcher.journal_codec import order_from_json, order_to_json, task_from_json, task_to_json
from dispatcher.orders import OrderRecord, TaskRecord
from schemas.config import DEFAULT_CLIENT
from schemas.orders import OrderState
from schemas.robot import Plan

PRUNE_SLACK = 100  # final orders past keep_whole before a prune: amortises its sort
FORMAT = 1


@dataclass
class _Order:
    seq: int
    rec: OrderRecord  # its `tasks` stay empty: tasks live in JournalState.tasks


class JournalState:
    """Orders, tasks, latest plans, task_done events and meta, as journal writes left them."""

    def __init__(self, keep_whole: int = KEEP_FINAL, archive_cap: int = MEMORY_INDEX) -> None:
        self.keep_whole = keep_whole
        self.archive_cap = archive_cap
        self.orders: dict[str, _Order] = {}
        self.tasks: dict[tuple[str, str], tuple[int, TaskRecord]] = {}
        self.plans: dict[str, Plan] = {}
        self.max_revision = -1
        self.meta: dict[str, str] = {}
        self.events: list[SaveEvent] = []
        self.done_total = 0  # task_done events ever, pruned ones too
        self.archive: OrderedDict[str, ArchivedOrder] = OrderedDict()
        self.final: set[str] = set()
        self._seq = -1

    # --- writes --------------------------------------------------------------------------

    def apply(self, ops: Iterable[JournalOp]) -> None:
        for op in ops:
            self._apply(op)
        if len(self.final) > self.keep_whole + PRUNE_SLACK:
            self.prune()

    def _apply(self, op: JournalOp) -> None:
        if isinstance(op, SaveOrder):
            o = op.order
            old = self.orders.get(o.order_id)
            if old is None:
                self._seq += 1
            rec = OrderRecord(o.order_id, o.raw, o.content_key, o.accepted_at, o.priority,
                              o.state, o.reason, owner=o.owner)
            self.orders[o.order_id] = _Order(old.seq if old else self._seq, rec)
            self._note_state(rec)
            for pos, t in enumerate(o.tasks.values()):
                self.tasks[t.key] = (pos, _copy_task(t))
        elif isinstance(op, SaveTask):
            old_task = self.tasks.get(op.task.key)
            self.tasks[op.task.key] = (old_task[0] if old_task else 0, _copy_task(op.task))
        elif isinstance(op, SaveOrderState):
            entry = self.orders.get(op.order_id)
            if entry is not None:
                entry.rec.state, entry.rec.reason = op.state, op.reason
                self._note_state(entry.rec)
        elif isinstance(op, SavePlan):
            have = self.plans.get(op.plan.robot_id)
            if have is None or op.plan.revision >= have.revision:
                self.plans[op.plan.robot_id] = op.plan
            self.max_revision = max(self.max_revision, op.plan.revision)
        elif isinstance(op, SaveEvent):
            self.events.append(op)
            self.done_total += op.kind == "task_done"
        elif isinstance(op, SaveMeta):
            self.meta[op.key] = op.value

    def _note_state(self, rec: OrderRecord) -> None:
        if rec.state.final:
            self.final.add(rec.order_id)
        else:
            self.final.discard(rec.order_id)

    def prune(self) -> None:
        """Cut the oldest final orders past `keep_whole` down to archive entries."""
        old = sorted(self.final, key=lambda oid: self.orders[oid].seq)
        gone = set(old[:max(0, len(old) - self.keep_whole)])
        for oid in sorted(gone, key=lambda o: self.orders[o].seq):
            r = self.orders.pop(oid).rec
            self.archive[oid] = ArchivedOrder(oid, content_digest(r.content_key),
                                              r.accepted_at, r.state, r.reason, r.owner)
        self.final -= gone
        self.tasks = {k: v for k, v in self.tasks.items() if k[0] not in gone}
        self.events = [e for e in self.events if e.order_id not in gone]
        while len(self.archive) > self.archive_cap:
            self.archive.popitem(last=False)

    # --- reads -----------------------------------------------------------------------------

    def load(self, keep_final: int = KEEP_FINAL) -> Snapshot:
        """Every open order and the `keep_final` latest final ones, as Journal.load."""
        by_seq = sorted(self.orders.values(), key=lambda e: e.seq)
        finals = [e for e in by_seq if e.rec.state.final]
        wanted = {e.rec.order_id for e in by_seq if not e.rec.state.final}
        wanted |= {e.rec.order_id for e in finals[len(finals) - keep_final:]} \
            if keep_final > 0 else set()
        tasks: dict[str, list[tuple[int, TaskRecord]]] = {}
        for (oid, _), (pos, t) in self.tasks.items():
            if oid in wanted:
                tasks.setdefault(oid, []).append((pos, t))
        snap = Snapshot(meta=dict(self.meta), plans=dict(self.plans),
                        max_revision=self.max_revision,
                        done_events=self.done_total)
        for e in by_seq:
            if e.rec.order_id not in wanted:
                continue
            r = e.rec
            rec = OrderRecord(r.order_id, r.raw, r.content_key, r.accepted_at, r.priority,
                              r.state, r.reason, owner=r.owner)
            rows = sorted(tasks.get(r.order_id, []), key=lambda pt: (pt[0], pt[1].task_id))
            rec.tasks = {t.task_id: _copy_task(t) for _, t in rows}
            snap.orders.append(rec)
        return snap

    def lookup(self, order_id: str) -> ArchivedOrder | None:
        e = self.orders.get(order_id)
        if e is None:
            return self.archive.get(order_id)
        r = e.rec
        return ArchivedOrder(order_id, r.content_key, r.accepted_at, r.state, r.reason,
                             r.owner or DEFAULT_CLIENT)

    def done_counts(self) -> dict[tuple[str, str], int]:
        out: dict[tuple[str, str], int] = {}
        for e in self.events:
            if e.kind == "task_done" and e.order_id is not None and e.task_id is not None:
                out[(e.order_id, e.task_id)] = out.get((e.order_id, e.task_id), 0) + 1
        return out

    # --- snapshots -------------------------------------------------------------------------

    def dump(self) -> bytes:
        """The whole state, compressed: an etcd snapshot's content."""
        doc = {
            "format": FORMAT, "seq_counter": self._seq,
            "orders": [{"seq": e.seq, **order_to_json(e.rec, with_tasks=False)}
                       for e in self.orders.values()],
            "tasks": [{"pos": pos, **task_to_json(t)} for pos, t in self.tasks.values()],
            "plans": [p.model_dump(mode="json") for p in self.plans.values()],
            "max_revision": self.max_revision, "meta": self.meta,
            "events": [[e.robot_id, e.kind, e.order_id, e.task_id, e.stamp]
                       for e in self.events],
            "done_total": self.done_total,
            "archive": [[a.order_id, a.content_key, a.accepted_at, a.state.value, a.reason,
                         a.owner] for a in self.archive.values()]}
        return zlib.compress(json.dumps(doc, separators=(",", ":")).encode(), 6)

    @classmethod
    def restore(cls, data: bytes, keep_whole: int = KEEP_FINAL,
                archive_cap: int = MEMORY_INDEX) -> JournalState:
        """The state `dump` wrote; JournalError when it cannot be read."""
        try:
            doc = json.loads(zlib.decompress(data))
            if doc.get("format") != FORMAT:
                raise ValueError(f"format {doc.get('format')!r}, this dispatcher reads {FORMAT}")
            return cls._from_doc(doc, keep_whole, archive_cap)
        except (zlib.error, ValueError, KeyError, TypeError) as exc:
            raise JournalError(f"etcd journal snapshot is unreadable: {type(exc).__name__} "
                               f"{exc}") from None

    @classmethod
    def _from_doc(cls, doc: dict[str, Any], keep_whole: int, archive_cap: int) -> JournalState:
        s = cls(keep_whole, archive_cap)
        s._seq = int(doc["seq_counter"])
        for d in doc["orders"]:
            rec = order_from_json(d)
            s.orders[rec.order_id] = _Order(int(d["seq"]), rec)
            s._note_state(rec)
        for d in doc["tasks"]:
            t = task_from_json(d)
            s.tasks[t.key] = (int(d["pos"]), t)
        s.plans = {p.robot_id: p for p in map(Plan.model_validate, doc["plans"])}
        s.max_revision = int(doc["max_revision"])
        s.meta = {str(k): str(v) for k, v in doc["meta"].items()}
        s.events = [SaveEvent(r, k, o, t, float(st)) for r, k, o, t, st in doc["events"]]
        s.done_total = int(doc["done_total"])
        for oid, ck, acc, state, reason, owner in doc["archive"]:
            s.archive[oid] = ArchivedOrder(oid, ck, float(acc), OrderState(state), reason, owner)
        return s


def _copy_task(t: TaskRecord) -> TaskRecord:
    """The fields a journal keeps (not the working `hint` and `left`), as a new record:
    the core goes on changing its own."""
    return TaskRecord(t.order_id, t.task_id, t.station, t.window, t.service_time, t.state,
                      t.robot_id, t.eta, t.arrived_at, t.started_at, t.done_at, t.at_risk,
                      t.code, t.reason)


__all__ = ["JournalState"]
