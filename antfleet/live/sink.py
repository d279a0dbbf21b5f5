"""Where `antfleet live` sends: foxglove-sdk's WebSocket server, and what late joiners need."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from antfleet.live.options import BACKLOG, MAX_MAP_BYTES, MAX_MESSAGE_BYTES, LiveError

if TYPE_CHECKING:  # the recorder's modules load when serving, not for `antfleet --help`
    from fleetlog.channels import Out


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
