"""The recorder's thin Zenoh shell: callbacks enqueue, one writer loop writes.

Zenoh callbacks only put `(kind, key, payload, receive_ns)` on a bounded `SampleQueue`
(`MAX_QUEUED` samples, `MAX_QUEUED_BYTES` of payload: a few seconds of a 100-robot fleet,
so only a flood or a stalled disk drops anything, and drops are counted per topic class).
The writer loop (the caller's thread) drains it into a `RunWriter`, closes a chunk every
`flush_period` seconds, rewrites the `recorder` metadata when losses change and reports
progress. A sample the writer raises on is counted (`failed`) and skipped: no payload ends
the recording. On stop the subscribers are undeclared first, then the queue is drained,
then the summary and footer are written.
"""

from __future__ import annotations

import os
import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from fleetbus import open_session
from fleetlog.errors import RecorderError
from fleetlog.record import RecordStats, RunWriter
from schemas.config import FleetConfig
from schemas.fleet import FleetClock
from schemas.keys import FleetKeys, parse_key
from schemas.transport import SessionSettings

FLUSH_PERIOD_S = 0.5
PROGRESS_PERIOD_S = 5.0
STATS_PERIOD_S = 5.0  # at most this often a `recorder` metadata record while losses grow
MAP_QUERY_TIMEOUT_S = 2.0
MAX_QUEUED = 10_000
"""Samples waiting for the writer: 10 s of a 100-robot fleet at 10 Hz, ~2 s of the writer's
own pace; beyond it a flood is dropped (and counted), not buffered without bound."""
MAX_QUEUED_BYTES = 64 * 1024 * 1024
"""Payload bytes waiting for the writer (8 of the largest contract message, the map)."""

_PUT, _ALIVE, _GONE = 0, 1, 2
Item = tuple[int, str, bytes, int]  # kind, key, payload, receive time (Unix ns)


def topic_class(key: str) -> str:
    """What drops are counted by: the key's kind (`robot_state`, ...) or `other`."""
    parsed = parse_key(key)
    return parsed.kind if parsed is not None else "other"


def _cost(key: str, size: int) -> int:
    return size + len(key)


class SampleQueue:
    """Bounded hand-over from the Zenoh callbacks (any thread) to the writer loop.

    A sample that does not fit (`max_items` samples or `max_bytes` of payload and keys)
    is dropped and counted by `topic_class`: a flood costs samples, never unbounded memory,
    and a callback never waits for the writer."""

    def __init__(self, max_items: int = MAX_QUEUED, max_bytes: int = MAX_QUEUED_BYTES) -> None:
        self.max_items = max_items
        self.max_bytes = max_bytes
        self._items: deque[Item] = deque()
        self._bytes = 0
        self._cv = threading.Condition()
        self._dropped: Counter[str] = Counter()

    def __len__(self) -> int:
        return len(self._items)

    def room_for(self, key: str, size: int) -> bool:
        """A lock-free early check, so a callback need not even copy a payload to drop it."""
        return len(self._items) < self.max_items and \
            self._bytes + _cost(key, size) <= self.max_bytes

    def put(self, item: Item) -> bool:
        """Queue `item`, or drop and count it if there is no room; True if queued."""
        cost = _cost(item[1], len(item[2]))
        with self._cv:
            if len(self._items) < self.max_items and self._bytes + cost <= self.max_bytes:
                self._items.append(item)
                self._bytes += cost
                self._cv.notify()
                return True
        self.drop(item[1])
        return False

    def drop(self, key: str) -> None:
        cls = topic_class(key)  # outside the lock: a regex match
        with self._cv:
            self._dropped[cls] += 1

    def get(self, timeout: float) -> Item | None:
        """The oldest sample, waiting up to `timeout` seconds; None if there is none."""
        with self._cv:
            if not self._items and not self._cv.wait_for(lambda: bool(self._items), timeout):
                return None
            item = self._items.popleft()
            self._bytes -= _cost(item[1], len(item[2]))
            return item

    def dropped(self) -> Counter[str]:
        with self._cv:
            return Counter(self._dropped)


@dataclass(frozen=True)
class RecorderOptions:
    out: str
    fleet: str = "default"
    config: FleetConfig | None = None
    clock: FleetClock | None = None
    flush_period_s: float = FLUSH_PERIOD_S
    progress_period_s: float = PROGRESS_PERIOD_S
    query_map: bool = True
    max_queued: int = MAX_QUEUED
    max_queued_bytes: int = MAX_QUEUED_BYTES


def record(settings: SessionSettings, opts: RecorderOptions, stop: threading.Event,
           progress: Callable[[str], None] | None = None) -> RecordStats:
    """Record the fleet's traffic into `opts.out` until `stop` is set; returns the counts."""
    import zenoh

    keys = FleetKeys(opts.fleet)
    q = SampleQueue(opts.max_queued, opts.max_queued_bytes)

    def on_sample(sample: Any) -> None:
        if sample.kind != zenoh.SampleKind.PUT:
            return
        t, key, payload = time.time_ns(), str(sample.key_expr), sample.payload
        if q.room_for(key, len(payload)):
            q.put((_PUT, key, payload.to_bytes(), t))
        else:
            q.drop(key)

    def on_token(sample: Any) -> None:
        alive = sample.kind == zenoh.SampleKind.PUT
        q.put((_ALIVE if alive else _GONE, str(sample.key_expr), b"", time.time_ns()))

    def on_reply(reply: Any) -> None:
        if reply.ok is not None:
            on_sample(reply.ok)

    try:
        fh = open(opts.out, "wb")  # noqa: SIM115 - closed in the finally below
    except OSError as exc:
        raise RecorderError(f"{opts.out}: cannot create the run file: {exc.strerror}") from None
    try:
        writer = RunWriter(fh, fleet=opts.fleet, config=opts.config, clock=opts.clock)
        with open_session(settings) as session:
            sub = session.declare_subscriber(keys.all(), on_sample)
            live = session.liveliness().declare_subscriber(keys.liveliness_all(), on_token,
                                                           history=True)
            if opts.query_map:
                # The dispatcher publishes the map once at start; a late recorder asks for it.
                session.get(keys.map(), on_reply, timeout=MAP_QUERY_TIMEOUT_S)
            if progress:
                progress(f"recording {keys.all()} to {opts.out}")
            try:
                write_loop(q, writer, stop, opts, progress)
            finally:
                sub.undeclare()
                live.undeclare()
        drain(q, writer)
        writer.stats.dropped = q.dropped()
        writer.close()
        if progress:
            progress(progress_line(writer.stats, fh.tell(), final=True))
        return writer.stats
    finally:
        fh.close()


def write_one(item: Item, writer: RunWriter) -> bool:
    """Write one sample; False (and counted in `failed`) if the writer raised on it."""
    kind, key, payload, t = item
    try:
        if kind == _PUT:
            writer.write_sample(key, payload, t)
        else:
            writer.write_liveliness(key, kind == _ALIVE, t)
    except Exception:  # one sample lost, not the recording: the file stays writable
        writer.stats.failed += 1
        return False
    return True


def drain(q: SampleQueue, writer: RunWriter) -> None:
    while (item := q.get(0.0)) is not None:
        write_one(item, writer)


def write_loop(q: SampleQueue, writer: RunWriter, stop: threading.Event,
               opts: RecorderOptions, progress: Callable[[str], None] | None) -> None:
    now = time.monotonic()
    next_flush = now + opts.flush_period_s
    next_report = now + opts.progress_period_s
    next_stats = now + STATS_PERIOD_S
    dirty = False
    while not stop.is_set():
        item = q.get(0.05)
        if item is not None:
            write_one(item, writer)
            dirty = True
        now = time.monotonic()
        if now >= next_stats:
            writer.stats.dropped = q.dropped()
            writer.write_stats()  # only if the losses changed: a cut file still says them
            next_stats = now + STATS_PERIOD_S
        if now >= next_flush:
            if dirty:
                writer.flush()
                dirty = False
            next_flush = now + opts.flush_period_s
        if progress and now >= next_report:
            writer.stats.dropped = q.dropped()
            progress(progress_line(writer.stats, _size(opts.out)))
            next_report = now + opts.progress_period_s


def _size(path: str) -> int:
    try:
        return os.path.getsize(path)
    except OSError:
        return 0


def progress_line(stats: RecordStats, size: int, final: bool = False) -> str:
    """Counts as the file holds them (derived Foxglove messages included), so the final
    line agrees with `antfleet log info`; then what was lost on the way."""
    head = "recorded" if final else "recording:"
    detail = ", ".join(f"{k} {n}" for k, n in sorted(stats.dropped.items()))
    dropped = f"{stats.dropped_total} dropped" + (f" (queue full: {detail})" if detail else "")
    return (f"{head} {stats.total} messages on {len(stats.messages)} topics "
            f"({stats.bus} from the bus, {stats.raw} of them raw, {stats.keyed} keyed; "
            f"{stats.derived} derived), {size} bytes; {dropped}, {stats.failed} failed")


_progress_line = progress_line  # the name tests and older callers use

__all__ = ["FLUSH_PERIOD_S", "MAX_QUEUED", "MAX_QUEUED_BYTES", "RecorderOptions", "SampleQueue",
           "drain", "progress_line", "record", "topic_class", "write_loop", "write_one"]
