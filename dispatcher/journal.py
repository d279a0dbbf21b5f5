"""The dispatcher's crash-safe journal: SQLite in WAL mode.

Holds every accepted order (its raw bytes and state), its tasks (state, robot,
times), each robot's latest plan (older revisions are dropped as new ones are
written; the MCAP log has them all), task_done events and the fleet clock. The
service commits the journal writes a batch of core commands carries *before*
it sends any reply or publication of that batch, so an accepted order is on
disk before its accept reply leaves. With WAL, `synchronous=NORMAL` (the
default) makes a commit durable against a killed process (SIGKILL: the WAL
is in the OS's hands) but not against power loss or a kernel crash; FULL
adds one fsync per commit (measured 5-12 ms here, which would eat the 50 ms
intake budget when several writes queue up).

On restart `load()` gives back everything the core needs to resume: orders
and tasks as they were (tasks done stay done), the last plan of each robot and
the highest revision, so new revisions keep increasing.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from dispatcher.archive import KEEP_FINAL, ArchivedOrder
from dispatcher.errors import DispatcherError
from dispatcher.orders import OrderRecord, TaskRecord
from schemas.config import DEFAULT_CLIENT
from schemas.orders import OrderState, OutcomeCode, TaskState, TimeWindow
from schemas.robot import Plan

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS orders (
    order_id TEXT PRIMARY KEY, seq INTEGER NOT NULL, raw BLOB NOT NULL,
    content_key TEXT NOT NULL, accepted_at REAL NOT NULL, priority INTEGER NOT NULL,
    state TEXT NOT NULL, reason TEXT, owner TEXT);
CREATE TABLE IF NOT EXISTS tasks (
    order_id TEXT NOT NULL, task_id TEXT NOT NULL, pos INTEGER NOT NULL,
    station TEXT NOT NULL, earliest REAL NOT NULL, latest REAL NOT NULL,
    service_time REAL NOT NULL, state TEXT NOT NULL, robot_id TEXT, eta REAL,
    arrived_at REAL, started_at REAL, done_at REAL, at_risk INTEGER NOT NULL,
    code TEXT, reason TEXT, PRIMARY KEY (order_id, task_id));
CREATE TABLE IF NOT EXISTS plans (
    revision INTEGER PRIMARY KEY, robot_id TEXT NOT NULL, plan TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS events (
    id INTEGER PRIMARY KEY AUTOINCREMENT, robot_id TEXT NOT NULL, kind TEXT NOT NULL,
    order_id TEXT, task_id TEXT, stamp REAL NOT NULL);
"""


class JournalError(DispatcherError):
    """The journal file cannot be opened or holds something unreadable (names the row)."""


def _lock(lock_path: Path, path: str) -> IO[bytes]:
    """An exclusive lock beside the journal: one dispatcher per journal file.

    SQLite's own locks allow several writers in turn; two dispatchers sharing one
    journal would each resume the other's orders and plans. The lock goes with the
    process (a SIGKILLed dispatcher leaves no stale lock)."""
    import fcntl
    import os

    try:
        fh = open(lock_path, "a+b")  # noqa: SIM115 - held for the journal's lifetime
    except OSError as exc:
        raise JournalError(f"{path}: cannot create its lock file {lock_path}: {exc}") from None
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.seek(0)
        who = fh.read(32).decode(errors="replace").strip() or "?"
        fh.close()
        raise JournalError(f"{path}: in use by another dispatcher (pid {who}); stop it, or "
                           "give this one its own --journal") from None
    fh.truncate(0)
    fh.write(str(os.getpid()).encode())
    fh.flush()
    return fh


# --- what the core asks to be written -------------------------------------------------------

@dataclass(frozen=True)
class SaveOrder:
    """Insert or update an order and all its tasks."""

    order: OrderRecord


@dataclass(frozen=True)
class SaveTask:
    task: TaskRecord


@dataclass(frozen=True)
class SaveOrderState:
    order_id: str
    state: OrderState
    reason: str | None = None


@dataclass(frozen=True)
class SavePlan:
    plan: Plan


@dataclass(frozen=True)
class SaveEvent:
    """A robot event worth keeping (task_done: the proof a task must never be redone)."""

    robot_id: str
    kind: str
    order_id: str | None
    task_id: str | None
    stamp: float


@dataclass(frozen=True)
class SaveMeta:
    key: str
    value: str


JournalOp = SaveOrder | SaveTask | SaveOrderState | SavePlan | SaveEvent | SaveMeta


@dataclass
class Snapshot:
    """Everything the journal holds, as the core resumes from it."""

    orders: list[OrderRecord] = field(default_factory=list)
    plans: dict[str, Plan] = field(default_factory=dict)
    max_revision: int = -1
    meta: dict[str, str] = field(default_factory=dict)
    done_events: int = 0

    @property
    def epoch(self) -> float | None:
        v = self.meta.get("epoch")
        return float(v) if v is not None else None


class Journal:
    """One SQLite file; use from one thread (the service's loop thread)."""

    def __init__(self, path: str | Path, synchronous: str = "NORMAL") -> None:
        self.path = str(path)
        self._lock = _lock(Path(f"{self.path}.lock"), self.path)
        try:
            self._db = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute(f"PRAGMA synchronous={synchronous}")
            self._db.executescript(_SCHEMA)
            self._migrate()
        except sqlite3.Error as exc:
            raise JournalError(f"{self.path}: cannot open journal: {exc}") from None
        self._seq = self._db.execute("SELECT COALESCE(MAX(seq), -1) FROM orders").fetchone()[0]

    def _migrate(self) -> None:
        """Journals written before tasks carried an outcome code, or orders an owner, gain
        the columns (an order without an owner is the default client's)."""
        for table, new in (("tasks", ("code", "reason")), ("orders", ("owner",))):
            cols = {row[1] for row in self._db.execute(f"PRAGMA table_info({table})")}
            for col in new:
                if col not in cols:
                    self._db.execute(f"ALTER TABLE {table} ADD COLUMN {col} TEXT")

    def close(self) -> None:
        self._db.close()
        self._lock.close()  # releases the flock

    def write(self, ops: Iterable[JournalOp]) -> int:
        """Apply `ops` in one transaction and commit; returns how many were written."""
        n = 0
        db = self._db
        db.execute("BEGIN IMMEDIATE")
        try:
            for op in ops:
                self._apply(op)
                n += 1
            db.execute("COMMIT")
        except BaseException:
            db.execute("ROLLBACK")
            raise
        return n

    def _apply(self, op: JournalOp) -> None:
        db = self._db
        if isinstance(op, SaveOrder):
            o = op.order
            row = db.execute("SELECT seq FROM orders WHERE order_id=?", (o.order_id,)).fetchone()
            if row is None:
                self._seq += 1
                seq = self._seq
            else:
                seq = row[0]
            db.execute(
                "INSERT OR REPLACE INTO orders (order_id, seq, raw, content_key, accepted_at,"
                " priority, state, reason, owner) VALUES (?,?,?,?,?,?,?,?,?)",
                (o.order_id, seq, o.raw, o.content_key, o.accepted_at, o.priority,
                 o.state.value, o.reason, o.owner))
            for pos, t in enumerate(o.tasks.values()):
                self._save_task(t, pos)
        elif isinstance(op, SaveTask):
            self._save_task(op.task, None)
        elif isinstance(op, SaveOrderState):
            db.execute("UPDATE orders SET state=?, reason=? WHERE order_id=?",
                       (op.state.value, op.reason, op.order_id))
        elif isinstance(op, SavePlan):
            db.execute("INSERT OR REPLACE INTO plans VALUES (?,?,?)",
                       (op.plan.revision, op.plan.robot_id, op.plan.model_dump_json()))
            # Only each robot's latest plan is ever read back; the MCAP log keeps them
            # all. Dropping the older ones keeps the file from growing with every replan.
            # The highest revision survives: it is always some robot's latest.
            db.execute("DELETE FROM plans WHERE robot_id=? AND revision<?",
                       (op.plan.robot_id, op.plan.revision))
        elif isinstance(op, SaveEvent):
            db.execute("INSERT INTO events (robot_id, kind, order_id, task_id, stamp) "
                       "VALUES (?,?,?,?,?)",
                       (op.robot_id, op.kind, op.order_id, op.task_id, op.stamp))
        else:
            db.execute("INSERT OR REPLACE INTO meta VALUES (?,?)", (op.key, op.value))

    def _save_task(self, t: TaskRecord, pos: int | None) -> None:
        if pos is None:
            row = self._db.execute("SELECT pos FROM tasks WHERE order_id=? AND task_id=?",
                                   (t.order_id, t.task_id)).fetchone()
            pos = row[0] if row else 0
        self._db.execute(
            "INSERT OR REPLACE INTO tasks (order_id, task_id, pos, station, earliest, latest,"
            " service_time, state, robot_id, eta, arrived_at, started_at, done_at, at_risk,"
            " code, reason) VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
            (t.order_id, t.task_id, pos, t.station, t.window.earliest, t.window.latest,
             t.service_time, t.state.value, t.robot_id, t.eta, t.arrived_at, t.started_at,
             t.done_at, int(t.at_risk), t.code.value if t.code else None, t.reason))

    def lookup(self, order_id: str) -> ArchivedOrder | None:
        """An order that left the dispatcher's memory, as the journal holds it (Archive)."""
        row = self._db.execute("SELECT content_key, accepted_at, state, reason, owner FROM "
                               "orders WHERE order_id=?", (order_id,)).fetchone()
        if row is None:
            return None
        try:
            return ArchivedOrder(order_id, row[0], float(row[1]), OrderState(row[2]), row[3],
                                 row[4] or DEFAULT_CLIENT)
        except ValueError:
            return None

    def add(self, order: ArchivedOrder) -> None:
        """Nothing to do: the journal wrote the order when it changed (Archive)."""

    def load(self, keep_final: int = KEEP_FINAL) -> Snapshot:
        """Read back every open order and the `keep_final` latest final ones (in acceptance
        order, tasks in order position); older final orders stay archived here."""
        db = self._db
        snap = Snapshot()
        snap.meta = dict(db.execute("SELECT key, value FROM meta").fetchall())
        finals = [OrderState(s).value for s in OrderState if OrderState(s).final]
        marks = ",".join("?" * len(finals))
        wanted = {r[0] for r in db.execute(
            f"SELECT order_id FROM orders WHERE state NOT IN ({marks}) UNION SELECT order_id "
            f"FROM (SELECT order_id FROM orders WHERE state IN ({marks}) ORDER BY seq DESC "
            "LIMIT ?)", (*finals, *finals, keep_final))}
        tasks: dict[str, list[TaskRecord]] = {}
        for row in db.execute(
                "SELECT order_id, task_id, station, earliest, latest, service_time, state,"
                " robot_id, eta, arrived_at, started_at, done_at, at_risk, code, reason"
                " FROM tasks ORDER BY order_id, pos"):
            if row[0] not in wanted:
                continue
            (oid, tid, station, e, lt, svc, state, rid, eta, arr, st, done, risk, code,
             why) = row
            try:
                tasks.setdefault(oid, []).append(TaskRecord(
                    oid, tid, station, TimeWindow(earliest=e, latest=lt), svc,
                    TaskState(state), rid, eta, arr, st, done, bool(risk),
                    OutcomeCode(code) if code else None, why))
            except ValueError as exc:
                raise JournalError(f"{self.path}: task {oid}/{tid} is unreadable: {exc}") from None
        for row in db.execute("SELECT order_id, raw, content_key, accepted_at, priority, state,"
                              " reason, owner FROM orders ORDER BY seq"):
            oid, raw, ck, acc, prio, state, reason, owner = row
            if oid not in wanted:
                continue
            try:
                rec = OrderRecord(oid, bytes(raw), ck, acc, prio, OrderState(state), reason,
                                  owner=owner or DEFAULT_CLIENT)
            except ValueError as exc:
                raise JournalError(f"{self.path}: order {oid} is unreadable: {exc}") from None
            rec.tasks = {t.task_id: t for t in tasks.get(oid, [])}
            snap.orders.append(rec)
        for rev, rid, text in db.execute(
                "SELECT revision, robot_id, plan FROM plans WHERE revision IN "
                "(SELECT MAX(revision) FROM plans GROUP BY robot_id)"):
            snap.plans[rid] = Plan.model_validate_json(text)
            snap.max_revision = max(snap.max_revision, rev)
        row = db.execute("SELECT COALESCE(MAX(revision), -1) FROM plans").fetchone()
        snap.max_revision = max(snap.max_revision, int(row[0]))
        snap.done_events = int(db.execute(
            "SELECT COUNT(*) FROM events WHERE kind='task_done'").fetchone()[0])
        return snap

    def done_counts(self) -> dict[tuple[str, str], int]:
        """How many task_done events each (order, task) got (tests: nothing done twice)."""
        rows = self._db.execute(
            "SELECT order_id, task_id, COUNT(*) FROM events WHERE kind='task_done' "
            "GROUP BY order_id, task_id").fetchall()
        return {(o, t): int(n) for o, t, n in rows}


__all__ = [
    "Journal", "JournalError", "JournalOp", "SaveEvent", "SaveMeta", "SaveOrder",
    "SaveOrderState", "SavePlan", "SaveTask", "Snapshot",
]
