"""The recorder's thin Zenoh shell: callbacks enqueue, one writer loop writes.

Zenoh callbacks only put `(kind, key, payload, receive_ns)` on a queue; the
writer loop (the caller's thread) drains it into a `RunWriter`, closes a chunk
every `flush_period` seconds and reports progress. On stop the subscribers are
undeclared first, then the queue is drained, then the summary and footer are written.
"""

from __future__ import annotations

import os
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from fleetlog.errors import RecorderError
from fleetlog.record import RecordStats, RunWriter
from schemas.config import FleetConfig
from schemas.fleet import FleetClock
from schemas.keys import FleetKeys
from schemas.transport import SessionSettings, open_session

FLUSH_PERIOD_S = 0.5
PROGRESS_PERIOD_S = 5.0
MAP_QUERY_TIMEOUT_S = 2.0

_PUT, _ALIVE, _GONE = 0, 1, 2


@dataclass(frozen=True)
class RecorderOptions:
    out: str
    fleet: str = "default"
    config: FleetConfig | None = None
    clock: FleetClock | None = None
    flush_period_s: float = FLUSH_PERIOD_S
    progress_period_s: float = PROGRESS_PERIOD_S
    query_map: bool = True


def record(settings: SessionSettings, opts: RecorderOptions, stop: threading.Event,
           progress: Callable[[str], None] | None = None) -> RecordStats:
    """Record the fleet's traffic into `opts.out` until `stop` is set; returns the counts."""
    import zenoh

    keys = FleetKeys(opts.fleet)
    q: queue.SimpleQueue[tuple[int, str, bytes, int]] = queue.SimpleQueue()

    def on_sample(sample: Any) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            q.put((_PUT, str(sample.key_expr), sample.payload.to_bytes(), time.time_ns()))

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
                _write_loop(q, writer, stop, opts, progress)
            finally:
                sub.undeclare()
                live.undeclare()
        _drain(q, writer)
        writer.close()
        if progress:
            progress(_progress_line(writer.stats, fh.tell(), final=True))
        return writer.stats
    finally:
        fh.close()


def _write_one(item: tuple[int, str, bytes, int], writer: RunWriter) -> None:
    kind, key, payload, t = item
    if kind == _PUT:
        writer.write_sample(key, payload, t)
    else:
        writer.write_liveliness(key, kind == _ALIVE, t)


def _drain(q: queue.SimpleQueue[tuple[int, str, bytes, int]], writer: RunWriter) -> None:
    while True:
        try:
            _write_one(q.get_nowait(), writer)
        except queue.Empty:
            return


def _write_loop(q: queue.SimpleQueue[tuple[int, str, bytes, int]], writer: RunWriter,
                stop: threading.Event, opts: RecorderOptions,
                progress: Callable[[str], None] | None) -> None:
    next_flush = time.monotonic() + opts.flush_period_s
    next_report = time.monotonic() + opts.progress_period_s
    dirty = False
    while not stop.is_set():
        try:
            _write_one(q.get(timeout=0.05), writer)
            dirty = True
        except queue.Empty:
            pass
        now = time.monotonic()
        if now >= next_flush:
            if dirty:
                writer.flush()
                dirty = False
            next_flush = now + opts.flush_period_s
        if progress and now >= next_report:
            progress(_progress_line(writer.stats, _size(opts.out)))
            next_report = now + opts.progress_period_s


def _size(path: str) -> int:
    try:
        return os.path.getsize(path)
    except OSError:
        return 0


def _progress_line(stats: RecordStats, size: int, final: bool = False) -> str:
    """Counts as the file holds them (derived Foxglove messages included), so the final
    line agrees with `antfleet log info`."""
    head = "recorded" if final else "recording:"
    return (f"{head} {stats.total} messages on {len(stats.messages)} topics "
            f"({stats.bus} from the bus, {stats.raw} of them raw; {stats.derived} derived), "
            f"{size} bytes")


__all__ = ["FLUSH_PERIOD_S", "RecorderOptions", "record"]
