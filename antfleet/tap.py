"""A read-only client of the fleet's bus whose callbacks only enqueue.

The dashboard (`antfleet web`) and the Foxglove live view (`antfleet live`) both
watch the fleet this way: Zenoh callbacks put samples and liveliness changes on the
recorder's bounded `SampleQueue` (a flood costs samples, counted, never memory, and
a callback never waits), and the owner drains them on its own thread. The map is
put once by the dispatcher at start, so the tap asks for it and asks again every
`MAP_RETRY_S` while none came. With `plan_history` an advanced subscriber with
history on `robots/*/plan` fetches each robot's current plan from the dispatcher's
publication cache, so a tap started after the dispatcher sees plans before the
next replan (a plan then arrives on both subscribers: owners drop repeats, `Once`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from dispatcher.client import NoRouter
from fleetbus import open_session
from schemas.keys import FleetKeys
from schemas.transport import SessionSettings

if TYPE_CHECKING:  # the recorder's modules load when watching, not for `antfleet --help`
    from fleetlog.recorder import SampleQueue

PUT, ALIVE, GONE = 0, 1, 2  # kinds of queued items
Item = tuple[int, str, bytes, int]  # kind, key, payload, time.time_ns() when heard
MAP_QUERY_TIMEOUT_S = 2.0
MAP_RETRY_S = 5.0  # ask again while no map came (the dispatcher may start after us)
MAX_QUEUED = 20_000
MAX_QUEUED_BYTES = 32 * 1024 * 1024
MAX_BATCH = 5_000  # items one drain takes, so a backlog cannot starve its owner's loop


class BusTap:
    """One client session on `fleet`: subscribers on `keys`, liveliness on `tokens`."""

    def __init__(self, settings: SessionSettings, fleet: str, keys: Sequence[str],
                 tokens: Sequence[str], plan_history: bool = False) -> None:
        from fleetlog.recorder import SampleQueue

        self.keys = FleetKeys(fleet)
        self.queue: SampleQueue = SampleQueue(MAX_QUEUED, MAX_QUEUED_BYTES)
        self._settings, self._subs, self._tokens = settings, tuple(keys), tuple(tokens)
        self._plan_history = plan_history
        self._session: Any = None
        self._decls: list[Any] = []
        self._map_asked = 0.0

    def _on_sample(self, sample: Any) -> None:
        import zenoh

        if sample.kind != zenoh.SampleKind.PUT:
            return
        t, key, payload = time.time_ns(), str(sample.key_expr), sample.payload
        if self.queue.room_for(key, len(payload)):
            self.queue.put((PUT, key, payload.to_bytes(), t))
        else:
            self.queue.drop(key)

    def _on_token(self, sample: Any) -> None:
        import zenoh

        alive = sample.kind == zenoh.SampleKind.PUT
        self.queue.put((ALIVE if alive else GONE, str(sample.key_expr), b"", time.time_ns()))

    def open(self) -> None:
        """Connect and declare; NoRouter (one line) when no router answers in time."""
        import zenoh.ext

        try:
            self._session = open_session(self._settings)
        except Exception as exc:  # noqa: BLE001 - zenoh.ZError is zenoh's own
            where = ", ".join(self._settings.connect) or "the config file's endpoints"
            raise NoRouter(f"no router at {where}: is antfleet up running? "
                           f"({str(exc).split(' at ')[0]})") from None
        s = self._session
        self._decls = [s.declare_subscriber(key, self._on_sample) for key in self._subs]
        self._decls += [s.liveliness().declare_subscriber(key, self._on_token, history=True)
                        for key in self._tokens]
        if self._plan_history:
            self._decls.append(zenoh.ext.declare_advanced_subscriber(
                s, self.keys.robot_plan("*"), self._on_sample,
                history=zenoh.ext.HistoryConfig(detect_late_publishers=True)))
        self.ask_map()

    def ask_map(self) -> None:
        """Query the dispatcher's map; the reply is queued as a sample."""
        def on_reply(reply: Any) -> None:
            if reply.ok is not None:
                self._on_sample(reply.ok)

        self._map_asked = time.monotonic()
        if self._session is not None:
            self._session.get(self.keys.map(), on_reply, timeout=MAP_QUERY_TIMEOUT_S)

    def map_overdue(self) -> bool:
        return time.monotonic() - self._map_asked > MAP_RETRY_S

    def drain(self, timeout: float) -> list[Item]:
        """Up to MAX_BATCH queued items, waiting up to `timeout` for the first."""
        first = self.queue.get(timeout)
        if first is None:
            return []
        items = [first]
        while len(items) < MAX_BATCH and (item := self.queue.get(0.0)) is not None:
            items.append(item)
        return items

    def dropped(self) -> int:
        """Samples lost to a full queue so far."""
        return sum(self.queue.dropped().values())

    def close(self) -> None:
        for d in self._decls:
            d.undeclare()
        self._decls = []
        if self._session is not None:
            self._session.close()
            self._session = None


def superseded_states(items: Sequence[Item]) -> set[int]:
    """Indexes of states superseded by a newer state of the same key in `items`: a
    viewer draws far fewer states than robots send, so only the newest is decoded."""
    last = {key: i for i, (kind, key, _, _) in enumerate(items)
            if kind == PUT and key.endswith("/state")}
    return {i for i, (kind, key, _, _) in enumerate(items)
            if kind == PUT and key.endswith("/state") and last[key] != i}


class Once:
    """Drops a plan equal to the last one on its key (a tap with `plan_history` hears each
    live plan twice). Bounded: past `max_keys` keys it forgets them all."""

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


__all__ = ["ALIVE", "GONE", "PUT", "BusTap", "Item", "Once", "superseded_states"]
