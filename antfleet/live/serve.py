"""`antfleet live`'s loop: drain the bus, derive a run file's messages, send, replay."""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from antfleet.live.bus import live_tap
from antfleet.live.options import (
    POLL_S,
    REPLAY_PERIOD_S,
    LiveOptions,
    LiveStats,
    parse_listen,
    ws_url,
)
from antfleet.live.sink import FoxgloveSink, Latch
from antfleet.tap import ALIVE, PUT, BusTap, Item, Once, superseded_states
from dispatcher.client import CONNECT_TIMEOUT_S

if TYPE_CHECKING:  # the recorder's modules load when serving, not for `antfleet --help`
    from fleetlog.channels import FleetChannels


class _Loop:
    """One server's state between loop turns."""

    def __init__(self, layout: FleetChannels, bus: BusTap, sink: FoxgloveSink,
                 latch: Latch, replay_due: threading.Event) -> None:
        self.layout, self.bus, self.sink, self.latch = layout, bus, sink, latch
        self.replay_due = replay_due
        self.stats = LiveStats()
        self.plans = Once()
        self.next_replay = time.monotonic() + REPLAY_PERIOD_S

    def turn(self) -> None:
        items = self.bus.drain(POLL_S)
        skip = superseded_states(items)
        self.stats.skipped_states += len(skip)
        for i, item in enumerate(items):
            kind, key, payload, _ = item
            if i in skip or (kind == PUT and key.endswith("/plan")
                             and self.plans.again(key, payload)):
                continue
            self.stats.samples += 1
            try:
                self._send(item)
            except Exception:  # noqa: BLE001 - no sample may stop the live view
                self.stats.failed += 1
        self._replay_when_due()
        self._ask_map_when_overdue()

    def _send(self, item: Item) -> None:
        from fleetlog.channels import Out

        kind, key, payload, t = item
        outs = self.layout.sample(key, payload, t) if kind == PUT else \
            self.layout.liveliness(key, kind == ALIVE, t)
        for out in outs:
            if not isinstance(out, Out):
                continue  # a metadata record: a run file's only
            if self.sink.log(out, out.log_time_ns):
                self.latch.keep(out)
                self.stats.sent += 1
            else:
                self.stats.too_large += 1

    def _replay_when_due(self) -> None:
        now = time.monotonic()
        if not (self.replay_due.is_set() or now >= self.next_replay):
            return
        self.replay_due.clear()
        self.next_replay = now + REPLAY_PERIOD_S
        t_now = time.time_ns()
        for out in self.latch.replay():
            try:
                self.sink.log(out, t_now)
            except Exception:  # noqa: BLE001 - counted; the next replay tries again
                self.stats.failed += 1

    def _ask_map_when_overdue(self) -> None:
        from fleetlog.foxglove import MAP_TOPIC

        if not self.latch.has(MAP_TOPIC) and self.bus.map_overdue():
            try:
                self.bus.ask_map()
            except Exception:  # noqa: BLE001 - a session in trouble: ask again later
                pass

    def summary(self) -> str:
        s, dropped = self.stats, self.bus.dropped()
        return (f"antfleet live: stopped; {s.samples} samples, {s.sent} messages sent, "
                f"{s.skipped_states} older states skipped, {dropped} dropped (queue full), "
                f"{s.too_large} too large, {s.failed} failed")


def serve(opts: LiveOptions, stop: threading.Event, say: Callable[[str], None] = print) -> int:
    """Serve the fleet to Foxglove clients until `stop` is set; returns 0."""
    from fleetlog.channels import FleetChannels
    from fleetlog.foxglove import MAP_TOPIC

    host, port = parse_listen(opts.listen)
    # Like every client: no router within the timeout is one line and exit 3; once
    # connected, the session follows a restarted router.
    settings = opts.settings if opts.settings.connect_timeout_s is not None else \
        dataclasses.replace(opts.settings, connect_timeout_s=CONNECT_TIMEOUT_S)
    bus = live_tap(settings, opts.fleet)
    latch = Latch(bus.keys.map())
    replay_due = threading.Event()

    def on_subscribe(topic: str) -> None:  # the server's thread: a flag only
        if latch.latched(topic):
            replay_due.set()

    sink = FoxgloveSink(host, port, f"antfleet {opts.fleet}", on_subscribe,
                        big=frozenset({MAP_TOPIC, bus.keys.map()}))
    loop = _Loop(FleetChannels(opts.fleet, opts.config), bus, sink, latch, replay_due)
    try:
        bus.open()
        url = ws_url(host, sink.server.port)
        say(f"antfleet live: fleet {opts.fleet!r} at {url} (Foxglove WebSocket, "
            f"foxglove.sdk.v1); open it in Foxglove or Lichtblick: Open connection > "
            f"Foxglove WebSocket > {url}; Ctrl-C stops it")
        while not stop.is_set():
            loop.turn()
        say(loop.summary())
        return 0
    finally:
        bus.close()
        sink.stop()
