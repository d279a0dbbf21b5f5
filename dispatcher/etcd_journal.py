"""The dispatcher's journal on etcd: a fenced log of write batches, snapshots, compaction.

Keys, under `<prefix>/<fleet>/` (`--journal etcd://.../<prefix>`):

- `leader`: the leader's name, on its lease (`dispatcher.leader`); the key's create
  revision is the leader's epoch;
- `journal/log/<seq>`: one `write(ops)` batch, `Z` + zlib(JSON {seq, epoch, ops}), or
  `C` + the header of a batch written in parts;
- `journal/chunk/<seq>/<i>`: the parts of a batch over CHUNK_BYTES (written first);
- `journal/snap`: the latest snapshot's header {seq, chunks, bytes, crc};
- `journal/snapdata/<seq>/<i>`: that snapshot, `JournalState.dump()` after batch `seq`.

**Fencing.** Every put is a transaction whose compare says the leader key was created
at this writer's epoch; a dispatcher whose lease expired (killed, paused, cut off) finds
the key gone or someone else's and its write fails: `Deposed`. The batch's own log key
must not exist yet either, so a replica that fell behind can never overwrite history;
a retry of a write whose answer was lost finds its own bytes there and counts as done.

**Snapshots and compaction, so the store stays bounded.** After SNAPSHOT_EVERY batches
(or SNAPSHOT_BYTES of them) the leader writes its whole state as a snapshot at the last
seq and, in the same fenced transaction as the new header, deletes the log and chunks
up to it and the previous snapshot's data. It then compacts etcd's key history up to the
revision of the *previous* snapshot, so a reader part-way through a consistent read
(always at one revision) has a whole snapshot period to finish; one that is slower gets
"compacted" and starts again. What stays is the state (bounded by `JournalState`'s
retention), at most SNAPSHOT_EVERY batches, and one snapshot period of history. Freed
pages in etcd's file are reused, not returned: the file stays at its high-water mark,
which this bounds (`etcdctl defrag` returns it).

**Readers.** `catch_up()` reads the log past the last batch applied, in one range
request a call; a gap (the leader snapshotted and deleted what this reader had not
read) makes it load the snapshot again. A leader applies its own batches once etcd has
committed them, so its replica is the log.
"""

from __future__ import annotations

import json
import time
import zlib
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from dispatcher.archive import KEEP_FINAL, ArchivedOrder
from dispatcher.errors import DispatcherError
from dispatcher.etcd_client import (
    EtcdClient,
    EtcdError,
    Kv,
    created_at,
    delete_op,
    kvs_of,
    prefix_end,
    put_op,
    range_op,
)
from dispatcher.journal import JournalError, JournalOp, Snapshot
from dispatcher.journal_codec import op_from_json, op_to_json
from dispatcher.journal_state import JournalState

CHUNK_BYTES = 1 << 20  # under etcd's default 1.5 MiB request limit, with room for the txn
SNAPSHOT_EVERY = 500  # batches between snapshots
SNAPSHOT_BYTES = 8 << 20  # ... or this many compressed bytes of them
READ_PAGE = 64  # log entries a range request reads
SEQ_DIGITS = 16


class Deposed(DispatcherError):
    """A fenced write failed: the leader key is no longer this writer's (names both epochs)."""


@dataclass(frozen=True)
class Fence:
    """A writer's claim: the leader key, created at `epoch` (its revision)."""

    leader_key: str
    epoch: int


class JournalKeys:
    def __init__(self, root: str) -> None:
        self.root = root.rstrip("/") + "/"
        self.leader = self.root + "leader"
        j = self.root + "journal/"
        self.journal = j
        self.log, self.chunk, self.snap, self.snapdata = (
            j + "log/", j + "chunk/", j + "snap", j + "snapdata/")

    def log_key(self, seq: int) -> str:
        return f"{self.log}{seq:0{SEQ_DIGITS}d}"

    def chunk_key(self, seq: int, i: int) -> str:
        return f"{self.chunk}{seq:0{SEQ_DIGITS}d}/{i:06d}"

    def snapdata_key(self, seq: int, i: int) -> str:
        return f"{self.snapdata}{seq:0{SEQ_DIGITS}d}/{i:06d}"

    def seq_of(self, log_key: str) -> int:
        return int(log_key[len(self.log):])


def fleet_root(prefix: str, fleet: str) -> str:
    return f"{prefix.strip('/')}/{fleet}/"


@dataclass
class JournalStats:
    writes: int = 0
    bytes: int = 0
    chunked: int = 0
    snapshots: int = 0
    snapshot_bytes: int = 0
    resyncs: int = 0
    retried_writes: int = 0  # writes found already committed (their answer was lost)


class EtcdJournal:
    """The journal of one fleet on etcd. `fence` set: it may write (the leader)."""

    def __init__(self, client: EtcdClient, root: str, keep_final: int = KEEP_FINAL,
                 snapshot_every: int = SNAPSHOT_EVERY) -> None:
        self.client = client
        self.keys = JournalKeys(root)
        self.keep_final = keep_final
        self.snapshot_every = snapshot_every
        self.state = JournalState(keep_whole=keep_final)
        self.seq = 0  # the last batch applied (seqs start at 1)
        self.fence: Fence | None = None
        self.stats = JournalStats()
        self._since_snap = (0, 0)  # (batches, bytes) since the last snapshot
        self._snap_revisions: list[int] = []  # revisions of the snapshots this writer made
        self.resync()

    # --- reading ---------------------------------------------------------------------------

    def resync(self) -> None:
        """Load the snapshot and the log after it, at one revision (retried if compacted)."""
        for _ in range(5):
            try:
                self._resync_once()
                return
            except EtcdError as exc:
                if "compacted" not in str(exc):
                    raise
        raise JournalError("etcd journal: could not read a consistent snapshot (compacted "
                           "under the reader five times)")

    def _resync_once(self) -> None:
        kvs, _, rev = self.client.range(self.keys.snap)
        state, seq = JournalState(keep_whole=self.keep_final), 0
        if kvs:
            head = _json(kvs[0].value, "snapshot header")
            seq = int(head["seq"])
            data = self._read_parts(self.keys.snapdata_key(seq, 0)[:-6], head, rev)
            state = JournalState.restore(data, keep_whole=self.keep_final)
        self.state, self.seq = state, seq
        self.stats.resyncs += 1
        self._read_log(rev)

    def _read_parts(self, prefix: str, head: dict[str, Any], rev: int) -> bytes:
        parts: list[bytes] = []
        start = prefix
        while True:
            kvs, more, _ = self.client.range(start, prefix_end(prefix), READ_PAGE, rev)
            parts += [kv.value for kv in kvs]
            if not more or not kvs:
                break
            start = kvs[-1].key + "\0"
        data = b"".join(parts)
        if len(parts) != int(head["chunks"]) or zlib.crc32(data) != int(head["crc"]):
            raise JournalError(f"etcd journal: {prefix} holds {len(parts)} of "
                               f"{head['chunks']} parts or a bad checksum")
        return data

    def _read_log(self, rev: int = 0) -> int:
        """Apply the log entries after `self.seq`; returns how many. A gap: resync."""
        n = 0
        while True:
            kvs, more, now = self.client.range(self.keys.log_key(self.seq + 1),
                                               prefix_end(self.keys.log), READ_PAGE, rev)
            rev = rev or now  # every page at the first one's revision
            for kv in kvs:
                if self.keys.seq_of(kv.key) != self.seq + 1:
                    self.resync()  # snapshotted past us
                    return n
                self._apply_entry(kv, rev)
                n += 1
            if not more or not kvs:
                return n

    def catch_up(self, also: Iterable[str] = ()) -> tuple[int, dict[str, Kv | None]]:
        """Apply what the log gained; also read the keys `also` in the same request.

        Returns (entries applied, {key: its key-value or None})."""
        extra = list(also)
        ok, rs, rev = self.client.txn([], [
            range_op(self.keys.log_key(self.seq + 1), prefix_end(self.keys.log), READ_PAGE),
            *[range_op(k) for k in extra]])
        log = kvs_of(rs[0].get("response_range", {})) if rs else []
        got = {k: next(iter(kvs_of(r.get("response_range", {}))), None)
               for k, r in zip(extra, rs[1:], strict=True)}
        n = 0
        for kv in log:
            if self.keys.seq_of(kv.key) != self.seq + 1:
                self.resync()
                return n, got
            self._apply_entry(kv, rev)
            n += 1
        if len(log) >= READ_PAGE:
            n += self._read_log()
        return n, got

    def _apply_entry(self, kv: Kv, rev: int) -> None:
        seq = self.keys.seq_of(kv.key)
        blob = kv.value
        if blob[:1] == b"C":
            head = _json(blob[1:], f"log entry {seq}")
            blob = self._read_parts(self.keys.chunk_key(seq, 0)[:-6], head, rev)
        elif blob[:1] == b"Z":
            blob = blob[1:]
        else:
            raise JournalError(f"etcd journal: log entry {seq} has an unknown format")
        doc = _json(_inflate(blob, seq), f"log entry {seq}")
        self.state.apply([op_from_json(d) for d in doc["ops"]])
        self.seq = seq

    # --- the Journal interface ---------------------------------------------------------------

    def load(self, keep_final: int = KEEP_FINAL) -> Snapshot:
        """What the core resumes from: the replica after catching up with the log."""
        self.catch_up()
        return self.state.load(keep_final)

    def lookup(self, order_id: str) -> ArchivedOrder | None:
        return self.state.lookup(order_id)

    def add(self, order: ArchivedOrder) -> None:
        """Nothing to do: the journal wrote the order when it changed (Archive)."""

    def done_counts(self) -> dict[tuple[str, str], int]:
        return self.state.done_counts()

    def close(self) -> None:
        self.client.close()

    # --- writing ---------------------------------------------------------------------------

    def write(self, ops: Iterable[JournalOp]) -> int:
        """Commit `ops` as the next log entry, fenced; then fold them in. Deposed when the
        leader key is not this writer's any more."""
        batch = list(ops)
        if not batch:
            return 0
        if self.fence is None:
            raise JournalError("etcd journal: written without a fence (not the leader)")
        seq = self.seq + 1
        doc = {"seq": seq, "epoch": self.fence.epoch, "ops": [op_to_json(o) for o in batch]}
        packed = zlib.compress(json.dumps(doc, separators=(",", ":")).encode(), 1)
        if len(packed) < CHUNK_BYTES:
            value = b"Z" + packed
        else:
            value = b"C" + self._put_parts(packed, lambda i: self.keys.chunk_key(seq, i))
            self.stats.chunked += 1
        self._put_entry(seq, value)
        self.state.apply(batch)
        self.seq = seq
        self.stats.writes += 1
        self.stats.bytes += len(packed)
        b, n = self._since_snap
        self._since_snap = (b + 1, n + len(packed))
        if self._since_snap[0] >= self.snapshot_every or self._since_snap[1] >= SNAPSHOT_BYTES:
            self.snapshot()
        return len(batch)

    def _fenced(self, success: list[dict[str, Any]],
                extra_compare: Sequence[dict[str, Any]] = (),
                failure: Sequence[dict[str, Any]] = ()) -> tuple[bool, list[Any], int]:
        assert self.fence is not None
        f = self.fence
        ok, rs, rev = self.client.txn([created_at(f.leader_key, f.epoch), *extra_compare],
                                      success, [range_op(f.leader_key), *failure])
        if not ok:
            holder = next(iter(kvs_of(rs[0].get("response_range", {}))), None) if rs else None
            if holder is None or holder.create_revision != f.epoch:
                now = f"epoch {holder.create_revision}" if holder else "no leader"
                raise Deposed(f"etcd refused the write of epoch {f.epoch}: the leader key "
                              f"{f.leader_key} now holds {now}")
        return ok, rs, rev

    def _put_entry(self, seq: int, value: bytes) -> None:
        key = self.keys.log_key(seq)
        ok, rs, _ = self._fenced([put_op(key, value)], [created_at(key, 0)], [range_op(key)])
        if ok:
            return
        mine = next(iter(kvs_of(rs[1].get("response_range", {}))), None)
        if mine is not None and mine.value == value:
            self.stats.retried_writes += 1  # an earlier attempt committed; its answer was lost
            return
        raise JournalError(f"etcd journal: entry {seq} was written by someone else: this "
                           "replica is behind the log (it must not lead)")

    def _put_parts(self, data: bytes, key_of: Callable[[int], str]) -> bytes:
        """Write `data` in CHUNK_BYTES parts (fenced); returns the header's JSON. Parts a
        writer left there before (it died before its header) go first: a reader counts
        every part under the prefix."""
        prefix = key_of(0)[:-6]
        self._fenced([delete_op(prefix, prefix_end(prefix))])
        n = 0
        for n, i in enumerate(range(0, len(data), CHUNK_BYTES), start=1):
            self._fenced([put_op(key_of(n - 1), data[i:i + CHUNK_BYTES])])
        return json.dumps({"chunks": n, "bytes": len(data), "crc": zlib.crc32(data)}).encode()

    def snapshot(self) -> None:
        """Write the state as of `self.seq`, drop the log before it, compact (module doc)."""
        seq = self.seq
        data = self.state.dump()
        head = json.loads(self._put_parts(data, lambda i: self.keys.snapdata_key(seq, i)))
        head["seq"] = seq
        mine = self.keys.snapdata_key(seq, 0)[:-6]
        # The log and chunks up to seq, and every other snapshot's data (the previous one,
        # and any a writer left without a header), go in the transaction of the header.
        drop = [delete_op(self.keys.log, self.keys.log_key(seq + 1)),
                delete_op(self.keys.chunk, self.keys.chunk_key(seq + 1, 0)),
                delete_op(self.keys.snapdata, mine),
                delete_op(prefix_end(mine), prefix_end(self.keys.snapdata))]
        _, _, rev = self._fenced([put_op(self.keys.snap, json.dumps(head).encode()), *drop])
        self._snap_revisions.append(rev)
        if len(self._snap_revisions) >= 2:
            self.client.compact(self._snap_revisions[-2])
        del self._snap_revisions[:-2]
        self._since_snap = (0, 0)
        self.stats.snapshots += 1
        self.stats.snapshot_bytes = len(data)


def _json(data: bytes, what: str) -> dict[str, Any]:
    try:
        doc = json.loads(data)
    except ValueError as exc:
        raise JournalError(f"etcd journal: {what} is not JSON: {exc}") from None
    if not isinstance(doc, dict):
        raise JournalError(f"etcd journal: {what} is not a JSON object")
    return doc


def _inflate(blob: bytes, seq: int) -> bytes:
    try:
        return zlib.decompress(blob)
    except zlib.error as exc:
        raise JournalError(f"etcd journal: log entry {seq} does not decompress: {exc}") from None


def wait_writable(journal: EtcdJournal, timeout: float) -> None:
    """Until a read of the journal succeeds (a cluster still electing), or EtcdError."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            journal.catch_up()
            return
        except EtcdError:
            if time.monotonic() >= deadline:
                raise


__all__ = ["CHUNK_BYTES", "Deposed", "EtcdJournal", "Fence", "JournalKeys", "JournalStats",
           "SNAPSHOT_EVERY", "fleet_root", "wait_writable"]
