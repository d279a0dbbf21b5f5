"""`antfleet live`: the running fleet as a Foxglove WebSocket server, with a run file's channels.

A Zenoh client of the fleet that subscribes as the recorder does (everything under
`antfleet/<fleet>/**`, liveliness with history, a `map` query at start, asked again every
5 s until a map comes), and serves what it hears with `foxglove-sdk`'s WebSocket server
(subprotocol `foxglove.sdk.v1`). Every sample goes through `fleetlog.channels.FleetChannels`,
the code the MCAP recorder writes with, so the live topics, schemas and message bytes are a
run file's: the bus topics as `json` with `jsonschema` schemas (raw and keyed channels for
what is not valid), and `/foxglove/map`, `/foxglove/robots`, `/foxglove/tf`,
`/foxglove/plans/<robot>`. Metadata records (map, clock) are a run file's only.

One subscription more than the recorder's: an advanced subscriber with history on
`robots/*/plan`, so a server started after the dispatcher still gets each robot's current
plan from the dispatcher's cache. Both subscribers deliver every live plan; a plan equal to
the last one on its key is sent once.

Threads: Zenoh callbacks only put samples on the recorder's bounded `SampleQueue` (a flood
costs samples, counted, never memory); the main thread drains it, derives and logs. Of the
states waiting together in the queue only each robot's newest is sent (states come in bursts
at up to 100 Hz a robot; a viewer draws far fewer). Nothing a sample holds can stop the
server: a sample that raises is counted and skipped. Messages over `MAX_MESSAGE_BYTES`
(1 MiB; maps 8 MiB) are not sent, and the SDK queues at most `BACKLOG` (256) messages for a
client that lags, so a stalled viewer costs bounded memory.

Late joiners: the SDK's server keeps no history, so a client connecting after the map was
published would never see it. The latest map (the derived grid and the raw `map` message),
every robot's scene entity (sent once per robot, at its first state) and each robot's latest
plan are re-logged on the next loop turn after any client subscribes to one of their
channels, and every `REPLAY_PERIOD_S` (2 s) anyway, with the time of sending.
"""
from __future__ import annotations

import dataclasses
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from dispatcher.client import CONNECT_TIMEOUT_S, NoRouter
from fleetbus import open_session
from schemas.config import FleetConfig
from schemas.keys import FleetKeys
from schemas.transport import SessionSettings

if TYPE_CHECKING:  # the recorder's modules load when serving, not for `antfleet --help`
    from fleetlog.channels import Out
    from fleetlog.recorder import SampleQueue

DEFAULT_LISTEN = "127.0.0.1:8765"  # Foxglove's and Lichtblick's default WebSocket URL
REPLAY_PERIOD_S = 2.0
MAP_QUERY_TIMEOUT_S = 2.0
MAP_RETRY_S = 5.0  # ask again while no map came (the dispatcher may start after us)
MAX_QUEUED = 20_000
MAX_QUEUED_BYTES = 32 * 1024 * 1024
MAX_BATCH = 5_000  # samples one loop turn takes, so a backlog cannot starve the replay
MAX_MESSAGE_BYTES = 1024 * 1024
"""Larger messages are not sent (their channel is still advertised): a 5,000-waypoint plan
is ~0.6 MB as poses; beyond is junk a viewer cannot use."""
MAX_MAP_BYTES = 8 * 1024 * 1024  # the map, the contract's largest message (as its model says)
BACKLOG = 256
"""Messages the SDK queues per client (its default 1,024); a slow client loses the oldest.
With the size caps this bounds what a stalled viewer can make the server hold."""
POLL_S = 0.05

_PUT, _ALIVE, _GONE = 0, 1, 2


class LiveError(Exception):
    """The live server cannot start: a bad --listen, or the address is taken."""


@dataclass(frozen=True)
class LiveOptions:
    settings: SessionSettings
    fleet: str = "default"
    listen: str = DEFAULT_LISTEN
    config: FleetConfig | None = None


@dataclass
class LiveStats:
    samples: int = 0
    sent: int = 0
    skipped_states: int = 0  # older states of a robot in a batch that held a newer one
    too_large: int = 0  # over MAX_MESSAGE_BYTES (maps: MAX_MAP_BYTES), not sent
    failed: int = 0


def parse_listen(text: str) -> tuple[str, int]:
    """`HOST:PORT` (IPv6 in brackets); LiveError naming the value."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or int(port) > 65535:
        raise LiveError(f"--listen {text!r}: expected HOST:PORT, e.g. {DEFAULT_LISTEN}")
    return host.strip("[]"), int(port)


def check_listen_free(listen: str) -> None:
    """LiveError unless `listen` can be bound now (for `up --live`, before it starts)."""
    host, port = parse_listen(listen)
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as exc:
            raise LiveError(f"cannot listen on {listen}: {exc.strerror} (another live "
                            "server? pick another with --live HOST:PORT)") from None


def ws_url(host: str, port: int) -> str:
    return f"ws://[{host}]:{port}" if ":" in host else f"ws://{host}:{port}"


class Latch:
    """What a late-joining client needs and the bus will not send again."""

    def __init__(self, map_key: str) -> None:
        from fleetlog.channels import MAX_TOPICS
        from fleetlog.foxglove import MAP_TOPIC, PLAN_TOPIC_PREFIX, ROBOTS_TOPIC

        self._latest_of = {MAP_TOPIC, map_key}
        self._plans, self._robots, self._max = PLAN_TOPIC_PREFIX, ROBOTS_TOPIC, MAX_TOPICS
        self._latest: dict[str, Out] = {}  # map topics and each plan topic: the newest
        self._scene: dict[bytes, Out] = {}  # each robot's entity (sent once per robot)

    def latched(self, topic: str) -> bool:
        """Whether a new subscriber to `topic` needs the replay."""
        return topic in self._latest_of or topic == self._robots or \
            topic.startswith(self._plans)

    def keep(self, out: Out) -> None:
        if out.topic in self._latest_of or out.topic.startswith(self._plans):
            self._latest[out.topic] = out
        elif out.topic == self._robots and len(self._scene) < self._max:
            self._scene[out.data] = out

    def has(self, topic: str) -> bool:
        return topic in self._latest

    def replay(self) -> list[Out]:
        return [*self._latest.values(), *self._scene.values()]


class FoxgloveSink:
    """foxglove-sdk channels made on first use from `Out` items, on a context of our own."""

    def __init__(self, host: str, port: int, name: str, on_subscribe: Callable[[str], None],
                 big: frozenset[str] = frozenset()) -> None:
        import foxglove
        from foxglove.websocket import ServerListener

        class Listener(ServerListener):
            def on_subscribe(self, client: Any, channel: Any) -> None:
                on_subscribe(str(channel.topic))  # a flag only: this is the server's thread

        self._fg = foxglove
        self._context = foxglove.Context()
        self._channels: dict[tuple[str, str], Any] = {}
        self._big = big  # topics allowed MAX_MAP_BYTES
        try:
            self.server = foxglove.start_server(name=name, host=host, port=port,
                                                context=self._context,
                                                server_listener=Listener(),
                                                message_backlog_size=BACKLOG)
        except RuntimeError as exc:  # FoxgloveError: Failed to bind port: ...
            raise LiveError(f"cannot listen on {host}:{port}: {exc} (another live server? "
                            "pick another with --listen HOST:PORT)") from None

    def log(self, out: Out, log_time_ns: int) -> bool:
        """Log `out` on its channel (made if new); False if it is too large to send."""
        ch = self._channels.get((out.topic, out.encoding))
        if ch is None:
            fg = self._fg
            # A channel without a schema is advertised with an empty one, as the run file
            # has it (schema id 0); the SDK would otherwise invent a name for a json one.
            schema = fg.Schema(name=out.schema, encoding="jsonschema",
                               data=out.schema_data() if out.schema_data else b"") \
                if out.schema else fg.Schema(name="", encoding="", data=b"")
            ch = fg.Channel(out.topic, schema=schema, message_encoding=out.encoding,
                            context=self._context, metadata=dict(out.metadata or {}))
            self._channels[(out.topic, out.encoding)] = ch
        if len(out.data) > (MAX_MAP_BYTES if out.topic in self._big else MAX_MESSAGE_BYTES):
            return False
        ch.log(out.data, log_time=log_time_ns)
        return True

    def stop(self) -> None:
        self.server.stop()


class LiveBus:
    """The client session: subscriptions as the recorder's, callbacks that only enqueue."""

    def __init__(self, settings: SessionSettings, fleet: str) -> None:
        from fleetlog.recorder import SampleQueue

        self.keys = FleetKeys(fleet)
        self.queue = SampleQueue(MAX_QUEUED, MAX_QUEUED_BYTES)
        self._settings = settings
        self._session: Any = None
        self._decls: list[Any] = []
        self._map_asked = 0.0

    def open(self) -> None:
        import zenoh
        import zenoh.ext

        def on_sample(sample: Any) -> None:
            if sample.kind != zenoh.SampleKind.PUT:
                return
            t, key, payload = time.time_ns(), str(sample.key_expr), sample.payload
            if self.queue.room_for(key, len(payload)):
                self.queue.put((_PUT, key, payload.to_bytes(), t))
            else:
                self.queue.drop(key)

        def on_token(sample: Any) -> None:
            alive = sample.kind == zenoh.SampleKind.PUT
            self.queue.put((_ALIVE if alive else _GONE, str(sample.key_expr), b"",
                            time.time_ns()))

        self._on_sample = on_sample
        try:
            self._session = open_session(self._settings)
        except Exception as exc:  # noqa: BLE001 - zenoh.ZError is zenoh's own
            where = ", ".join(self._settings.connect) or "the config file's endpoints"
            raise NoRouter(f"no router at {where}: is antfleet up running? "
                           f"({str(exc).split(' at ')[0]})") from None
        self._decls = [
            self._session.declare_subscriber(self.keys.all(), on_sample),
            self._session.liveliness().declare_subscriber(self.keys.liveliness_all(), on_token,
                                                          history=True),
            # The dispatcher's plan publishers cache each robot's last plan; without this, a
            # server started after them would draw no plan until the next replan.
            zenoh.ext.declare_advanced_subscriber(
                self._session, self.keys.robot_plan("*"), on_sample,
                history=zenoh.ext.HistoryConfig(detect_late_publishers=True))]
        self.ask_map()

    def ask_map(self) -> None:
        """The dispatcher puts the map once at start; a later client asks for it."""
        def on_reply(reply: Any) -> None:
            if reply.ok is not None:
                self._on_sample(reply.ok)

        self._map_asked = time.monotonic()
        if self._session is not None:
            self._session.get(self.keys.map(), on_reply, timeout=MAP_QUERY_TIMEOUT_S)

    def map_overdue(self) -> bool:
        return time.monotonic() - self._map_asked > MAP_RETRY_S

    def close(self) -> None:
        for d in self._decls:
            d.undeclare()
        self._decls = []
        if self._session is not None:
            self._session.close()
            self._session = None


class Once:
    """Drops a plan equal to the last one on its key: the plain and the advanced subscriber
    both deliver every live plan. Bounded: past `max_keys` keys it forgets them all."""

    def __init__(self, max_keys: int = 4096) -> None:
        self._last: dict[str, bytes] = {}
        self._max = max_keys

    def again(self, key: str, payload: bytes) -> bool:
        if self._last.get(key) == payload:
            return True
        if len(self._last) >= self._max:
            self._last.clear()
        self._last[key] = payload
        return False


def batch(queue: SampleQueue, timeout: float) -> list[tuple[int, str, bytes, int]]:
    """Up to MAX_BATCH queued samples, waiting up to `timeout` for the first."""
    first = queue.get(timeout)
    if first is None:
        return []
    items = [first]
    while len(items) < MAX_BATCH and (item := queue.get(0.0)) is not None:
        items.append(item)
    return items


def superseded_states(items: list[tuple[int, str, bytes, int]]) -> set[int]:
    """Indexes of states superseded by a newer state of the same key in `items`."""
    last = {key: i for i, (kind, key, _, _) in enumerate(items)
            if kind == _PUT and key.endswith("/state")}
    return {i for i, (kind, key, _, _) in enumerate(items)
            if kind == _PUT and key.endswith("/state") and last[key] != i}


def serve(opts: LiveOptions, stop: threading.Event, say: Callable[[str], None] = print) -> int:
    """Serve the fleet to Foxglove clients until `stop` is set; returns 0."""
    from fleetlog.channels import FleetChannels, Out
    from fleetlog.foxglove import MAP_TOPIC

    host, port = parse_listen(opts.listen)
    # Like every client: no router within the timeout is one line and exit 3; once
    # connected, the session follows a restarted router.
    settings = opts.settings if opts.settings.connect_timeout_s is not None else \
        dataclasses.replace(opts.settings, connect_timeout_s=CONNECT_TIMEOUT_S)
    layout = FleetChannels(opts.fleet, opts.config)
    bus = LiveBus(settings, opts.fleet)
    latch = Latch(bus.keys.map())
    replay_due = threading.Event()

    def on_subscribe(topic: str) -> None:
        if latch.latched(topic):
            replay_due.set()

    sink = FoxgloveSink(host, port, f"antfleet {opts.fleet}", on_subscribe,
                        big=frozenset({MAP_TOPIC, bus.keys.map()}))
    stats = LiveStats()
    plans = Once()
    try:
        bus.open()
        url = ws_url(host, sink.server.port)
        say(f"antfleet live: fleet {opts.fleet!r} at {url} (Foxglove WebSocket, "
            f"foxglove.sdk.v1); open it in Foxglove or Lichtblick: Open connection > "
            f"Foxglove WebSocket > {url}; Ctrl-C stops it")
        next_replay = time.monotonic() + REPLAY_PERIOD_S
        while not stop.is_set():
            items = batch(bus.queue, POLL_S)
            skip = superseded_states(items)
            stats.skipped_states += len(skip)
            for i, (kind, key, payload, t) in enumerate(items):
                if i in skip or (kind == _PUT and key.endswith("/plan")
                                 and plans.again(key, payload)):
                    continue
                stats.samples += 1
                try:
                    outs = layout.sample(key, payload, t) if kind == _PUT else \
                        layout.liveliness(key, kind == _ALIVE, t)
                    for out in outs:
                        if isinstance(out, Out):
                            if sink.log(out, out.log_time_ns):
                                latch.keep(out)
                                stats.sent += 1
                            else:
                                stats.too_large += 1
                except Exception:  # noqa: BLE001 - no sample may stop the live view
                    stats.failed += 1
            now = time.monotonic()
            if replay_due.is_set() or now >= next_replay:
                replay_due.clear()
                next_replay = now + REPLAY_PERIOD_S
                t_now = time.time_ns()
                for out in latch.replay():
                    try:
                        sink.log(out, t_now)
                    except Exception:  # noqa: BLE001 - counted; the next replay tries again
                        stats.failed += 1
            if not latch.has(MAP_TOPIC) and bus.map_overdue():
                try:
                    bus.ask_map()
                except Exception:  # noqa: BLE001 - a session in trouble: ask again later
                    pass
        dropped = sum(bus.queue.dropped().values())
        say(f"antfleet live: stopped; {stats.samples} samples, {stats.sent} messages sent, "
            f"{stats.skipped_states} older states skipped, {dropped} dropped (queue full), "
            f"{stats.too_large} too large, {stats.failed} failed")
        return 0
    finally:
        bus.close()
        sink.stop()


__all__ = ["DEFAULT_LISTEN", "LiveError", "LiveOptions", "REPLAY_PERIOD_S", "check_listen_free",
           "parse_listen", "serve", "ws_url"]
