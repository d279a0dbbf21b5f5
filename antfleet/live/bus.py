"""What `antfleet live` hears: the recorder's subscriptions, and the batches it drains."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

from antfleet.live.options import (
    MAP_QUERY_TIMEOUT_S,
    MAP_RETRY_S,
    MAX_BATCH,
    MAX_QUEUED,
    MAX_QUEUED_BYTES,
)
from dispatcher.client import NoRouter
from fleetbus import open_session
from schemas.keys import FleetKeys
from schemas.transport import SessionSettings

if TYPE_CHECKING:  # the recorder's modules load when serving, not for `antfleet --help`
    from fleetlog.recorder import SampleQueue

PUT, ALIVE, GONE = 0, 1, 2  # kinds of queued samples
Item = tuple[int, str, bytes, int]  # kind, key, payload, time.time_ns() when heard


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
                self.queue.put((PUT, key, payload.to_bytes(), t))
            else:
                self.queue.drop(key)

        def on_token(sample: Any) -> None:
            alive = sample.kind == zenoh.SampleKind.PUT
            self.queue.put((ALIVE if alive else GONE, str(sample.key_expr), b"",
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


def batch(queue: SampleQueue, timeout: float) -> list[Item]:
    """Up to MAX_BATCH queued samples, waiting up to `timeout` for the first."""
    first = queue.get(timeout)
    if first is None:
        return []
    items = [first]
    while len(items) < MAX_BATCH and (item := queue.get(0.0)) is not None:
        items.append(item)
    return items


def superseded_states(items: list[Item]) -> set[int]:
    """Indexes of states superseded by a newer state of the same key in `items`."""
    last = {key: i for i, (kind, key, _, _) in enumerate(items)
            if kind == PUT and key.endswith("/state")}
    return {i for i, (kind, key, _, _) in enumerate(items)
            if kind == PUT and key.endswith("/state") and last[key] != i}
