"""The dashboard's Zenoh shell: callbacks enqueue, `pump` folds into the view.

Zenoh callbacks only put samples on the recorder's bounded `SampleQueue` (a flood
costs samples, counted, never memory, and a callback never waits). `pump` runs on
the server's event loop, so the view has one writer and needs no lock. States come
at up to 100 Hz per robot; only the latest of each robot in a batch is decoded,
since the page draws at 10 Hz: the rest would cost CPU and show nothing.
"""

from __future__ import annotations

import time
from typing import Any

from antfleet.web.view import FleetView
from dispatcher.client import NoRouter
from fleetbus import open_session
from fleetlog.recorder import SampleQueue
from schemas.keys import FleetKeys
from schemas.transport import SessionSettings

MAP_QUERY_TIMEOUT_S = 2.0
MAP_RETRY_S = 5.0  # ask again while no map came (the dispatcher may start after us)
MAX_QUEUED = 20_000
MAX_QUEUED_BYTES = 32 * 1024 * 1024
MAX_BATCH = 5_000  # samples one pump takes, so a backlog cannot stall the event loop

_PUT, _ALIVE, _GONE = 0, 1, 2


class Bridge:
    """One client session on the fleet's bus feeding a `FleetView`."""

    def __init__(self, settings: SessionSettings, view: FleetView) -> None:
        self.view = view
        self.keys = FleetKeys(view.fleet)
        self.queue = SampleQueue(MAX_QUEUED, MAX_QUEUED_BYTES)
        self._settings = settings
        self._session: Any = None
        self._decls: list[Any] = []
        self._map_asked = 0.0

    def open(self) -> None:
        import zenoh

        def on_sample(sample: Any) -> None:
            if sample.kind != zenoh.SampleKind.PUT:
                return
            key, payload = str(sample.key_expr), sample.payload
            if self.queue.room_for(key, len(payload)):
                self.queue.put((_PUT, key, payload.to_bytes(), 0))
            else:
                self.queue.drop(key)

        def on_token(sample: Any) -> None:
            alive = sample.kind == zenoh.SampleKind.PUT
            self.queue.put((_ALIVE if alive else _GONE, str(sample.key_expr), b"", 0))

        self._on_sample = on_sample
        try:
            self._session = open_session(self._settings)
        except Exception as exc:  # noqa: BLE001 - zenoh.ZError is zenoh's own
            where = ", ".join(self._settings.connect) or "the config file's endpoints"
            raise NoRouter(f"no router at {where}: is antfleet up running? "
                           f"({str(exc).split(' at ')[0]})") from None
        k = self.keys
        # One subscriber per kind, not one on `**`: the secure deployment's client role may
        # read states, statuses and the map but not plans or events, and an ACL judges a
        # declaration by its key, so `**` would show nothing and these show what they may.
        self._decls = [self._session.declare_subscriber(key, on_sample) for key in (
            k.robot_state(), k.robot_plan(), k.robot_events(), k.order_status(),
            k.fleet_status(), k.map())]
        self._decls += [self._session.liveliness().declare_subscriber(key, on_token, history=True)
                        for key in (k.robot_alive(), k.dispatcher_alive())]
        self.ask_map()

    def ask_map(self) -> None:
        """The dispatcher puts the map once at start; a later server asks for it."""
        def on_reply(reply: Any) -> None:
            if reply.ok is not None:
                self._on_sample(reply.ok)

        self._map_asked = time.monotonic()
        if self._session is not None:
            self._session.get(self.keys.map(), on_reply, timeout=MAP_QUERY_TIMEOUT_S)

    def pump(self) -> int:
        """Fold what has arrived into the view (latest state per robot); returns how many."""
        batch: list[tuple[int, str, bytes, int]] = []
        while len(batch) < MAX_BATCH and (item := self.queue.get(0.0)) is not None:
            batch.append(item)
        latest_state = {key: i for i, (kind, key, _, _) in enumerate(batch)
                        if kind == _PUT and key.endswith("/state")}
        keep = set(latest_state.values())
        for i, (kind, key, payload, _) in enumerate(batch):
            if kind == _PUT and key.endswith("/state") and i not in keep:
                continue
            try:
                if kind == _PUT:
                    self.view.apply(key, payload)
                else:
                    self.view.apply_token(key, kind == _ALIVE)
            except Exception:  # noqa: BLE001 - no payload may stop the dashboard
                self.view.dropped["failed"] += 1
        if self.view.map_json is None and time.monotonic() - self._map_asked > MAP_RETRY_S:
            try:
                self.ask_map()
            except Exception:  # noqa: BLE001 - a session in trouble: ask again next time
                self._map_asked = time.monotonic()
        return len(batch)

    def dropped_by_queue(self) -> int:
        return sum(self.queue.dropped().values())

    def close(self) -> None:
        for d in self._decls:
            d.undeclare()
        self._decls = []
        if self._session is not None:
            self._session.close()
            self._session = None


__all__ = ["Bridge"]
