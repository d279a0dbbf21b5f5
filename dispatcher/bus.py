"""The dispatcher's seam to the bus: a `Bus` protocol, a Zenoh side and an in-memory side.

As with httpx's transports, the service talks only to `Bus`; `ZenohBus` carries
it over a real session and `MemoryBus` keeps everything in the process so unit
tests can drive the whole service without a router. Callbacks registered here
run on the transport's threads: they must only enqueue (the service does the
work on its own loop thread).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol


class IncomingQuery(Protocol):
    """A request on a queryable; replied to exactly once, from any thread."""

    @property
    def payload(self) -> bytes: ...

    @property
    def key(self) -> str:
        """The key expression the query asked for (a queryable may serve a wildcard)."""
        ...

    def reply_ok(self, payload: bytes) -> None: ...

    def reply_err(self, payload: bytes) -> None: ...


QueryHandler = Callable[[IncomingQuery], None]
SampleHandler = Callable[[str, bytes], None]
LivelinessHandler = Callable[[str, bool], None]
"""Called with (key, alive): True when a token appears, False when it goes."""


class Bus(Protocol):
    """What the dispatcher service needs from a transport."""

    def serve(self, key: str, handler: QueryHandler) -> None:
        """Declare a queryable on `key`."""

    def subscribe(self, key: str, handler: SampleHandler) -> None:
        """Subscribe to samples on the key expression `key`."""

    def watch_liveliness(self, key: str, handler: LivelinessHandler) -> None:
        """Follow liveliness tokens matching `key`, including those already present."""

    def declare_token(self, key: str) -> None:
        """Hold a liveliness token on `key` until the bus closes."""

    def publish(self, key: str, payload: bytes) -> None:
        """Put one sample on `key`."""

    def publish_cached(self, key: str, payload: bytes) -> None:
        """Put on `key` through a publisher that keeps the last sample for late joiners."""

    def connected(self) -> bool:
        """Whether the session has a router now (every robot's token drops without one)."""

    def close(self) -> None:
        """Undeclare everything; later calls are errors."""


# --- in-memory side -----------------------------------------------------------------------

def key_matches(expr: str, key: str) -> bool:
    """Zenoh key-expression matching for the `*` (one chunk) and `**` (any chunks) wildcards."""
    return _match(expr.split("/"), key.split("/"))


def _match(expr: list[str], key: list[str]) -> bool:
    if not expr:
        return not key
    head, rest = expr[0], expr[1:]
    if head == "**":
        return any(_match(rest, key[i:]) for i in range(len(key) + 1))
    if not key:
        return False
    return (head == "*" or head == key[0]) and _match(rest, key[1:])


@dataclass
class MemoryReply:
    ok: bool
    payload: bytes


@dataclass
class MemoryQuery:
    """A query delivered by `MemoryBus.query`; replies are collected for the caller."""

    payload: bytes
    key: str = ""
    replies: list[MemoryReply] = field(default_factory=list)
    done: threading.Event = field(default_factory=threading.Event)

    def reply_ok(self, payload: bytes) -> None:
        self.replies.append(MemoryReply(True, payload))
        self.done.set()

    def reply_err(self, payload: bytes) -> None:
        self.replies.append(MemoryReply(False, payload))
        self.done.set()


class MemoryBus:
    """An in-process bus: what the service publishes is recorded, tests inject the rest."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._queryables: dict[str, QueryHandler] = {}
        self._subs: list[tuple[str, SampleHandler]] = []
        self._watchers: list[tuple[str, LivelinessHandler]] = []
        self.tokens: set[str] = set()
        self.published: list[tuple[str, bytes]] = []
        self.cached: dict[str, bytes] = {}
        self.closed = False
        self.link_up = True

    # Bus protocol
    def serve(self, key: str, handler: QueryHandler) -> None:
        self._queryables[key] = handler

    def subscribe(self, key: str, handler: SampleHandler) -> None:
        self._subs.append((key, handler))

    def watch_liveliness(self, key: str, handler: LivelinessHandler) -> None:
        self._watchers.append((key, handler))
        for token in sorted(self.tokens):
            if key_matches(key, token):
                handler(token, True)

    def declare_token(self, key: str) -> None:
        self.set_alive(key, True)

    def publish(self, key: str, payload: bytes) -> None:
        self._deliver(key, payload)

    def publish_cached(self, key: str, payload: bytes) -> None:
        self.cached[key] = payload
        self._deliver(key, payload)

    def connected(self) -> bool:
        return self.link_up

    def close(self) -> None:
        self.closed = True

    # test side
    def query(self, key: str, payload: bytes) -> MemoryQuery:
        """Send a query to the queryable on `key`; the reply arrives once the service pumps."""
        q = MemoryQuery(payload, key)
        handler = next((h for k, h in self._queryables.items() if key_matches(k, key)), None)
        if handler is None:
            raise LookupError(f"no queryable on {key!r}")
        handler(q)
        return q

    def put(self, key: str, payload: bytes) -> None:
        """Inject a sample as another process would publish it."""
        self._deliver(key, payload)

    def set_alive(self, key: str, alive: bool) -> None:
        """Create or drop a liveliness token."""
        if alive:
            self.tokens.add(key)
        else:
            self.tokens.discard(key)
        for expr, handler in list(self._watchers):
            if key_matches(expr, key):
                handler(key, alive)

    def published_on(self, key_expr: str) -> list[bytes]:
        with self._lock:
            return [p for k, p in self.published if key_matches(key_expr, k)]

    def _deliver(self, key: str, payload: bytes) -> None:
        with self._lock:
            self.published.append((key, payload))
        for expr, handler in list(self._subs):
            if key_matches(expr, key):
                handler(key, payload)


# --- Zenoh side ---------------------------------------------------------------------------

class _ZenohQuery:
    """Wraps a zenoh.Query so it can be answered later from the service's loop thread.

    Replying from another thread works in zenoh-python 1.x as long as the
    query object is kept; `drop()` sends the final reply marker at once
    instead of when the object is garbage-collected.
    """

    def __init__(self, query: Any) -> None:
        self._query = query
        raw = query.payload
        self._payload = raw.to_bytes() if raw is not None else b""

    @property
    def payload(self) -> bytes:
        return self._payload

    @property
    def key(self) -> str:
        return str(self._query.key_expr)

    def reply_ok(self, payload: bytes) -> None:
        try:
            self._query.reply(self._query.key_expr, payload)
        finally:
            self._query.drop()

    def reply_err(self, payload: bytes) -> None:
        try:
            self._query.reply_err(payload)
        finally:
            self._query.drop()


class ZenohBus:
    """The `Bus` over an open zenoh session (the caller owns and closes the session)."""

    def __init__(self, session: Any) -> None:
        self._session = session
        self._entities: list[Any] = []
        self._cached: dict[str, Any] = {}
        self._lock = threading.Lock()

    def serve(self, key: str, handler: QueryHandler) -> None:
        self._entities.append(
            self._session.declare_queryable(key, lambda q: handler(_ZenohQuery(q))))

    def subscribe(self, key: str, handler: SampleHandler) -> None:
        self._entities.append(self._session.declare_subscriber(
            key, lambda s: handler(str(s.key_expr), s.payload.to_bytes())))

    def watch_liveliness(self, key: str, handler: LivelinessHandler) -> None:
        import zenoh

        def on_sample(s: Any) -> None:
            handler(str(s.key_expr), s.kind == zenoh.SampleKind.PUT)

        self._entities.append(
            self._session.liveliness().declare_subscriber(key, on_sample, history=True))

    def declare_token(self, key: str) -> None:
        self._entities.append(self._session.liveliness().declare_token(key))

    def publish(self, key: str, payload: bytes) -> None:
        # A plain put: order status keys are one per order, so declared publishers would pile up.
        self._session.put(key, payload)

    def connected(self) -> bool:
        try:
            return bool(list(self._session.info.routers_zid()))
        except Exception:  # noqa: BLE001 - a closing session: as good as no router
            return False

    def publish_cached(self, key: str, payload: bytes) -> None:
        import zenoh.ext

        with self._lock:
            pub = self._cached.get(key)
            if pub is None:
                pub = self._cached[key] = zenoh.ext.declare_advanced_publisher(
                    self._session, key, cache=zenoh.ext.CacheConfig(max_samples=1),
                    publisher_detection=True)
        pub.put(payload)

    def close(self) -> None:
        with self._lock:
            entities = [*self._entities, *self._cached.values()]
            self._entities.clear()
            self._cached.clear()
        for e in reversed(entities):
            e.undeclare()


__all__ = [
    "Bus", "IncomingQuery", "LivelinessHandler", "MemoryBus", "MemoryQuery", "MemoryReply",
    "QueryHandler", "SampleHandler", "ZenohBus", "key_matches",
]
