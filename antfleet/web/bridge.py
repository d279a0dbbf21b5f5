"""The dashboard's Zenoh shell: a `BusTap` enqueues, `pump` folds into the view.

`pump` runs on the server's event loop, so the view has one writer and needs no
lock. States come at up to 100 Hz per robot; only the latest of each robot in a
batch is decoded, since the page draws at 10 Hz: the rest would cost CPU and show
nothing. Plans come with history (the dispatcher's publication cache), so a
dashboard opened on a running fleet draws every robot's path at once.
"""

from __future__ import annotations

from antfleet.tap import ALIVE, PUT, BusTap, Once, superseded_states
from antfleet.web.view import FleetView
from schemas.keys import FleetKeys
from schemas.transport import SessionSettings


class Bridge:
    """One client session on the fleet's bus feeding a `FleetView`."""

    def __init__(self, settings: SessionSettings, view: FleetView) -> None:
        self.view = view
        k = FleetKeys(view.fleet)
        # One subscriber per kind, not one on `**`: the secure deployment's client role may
        # read states, statuses and the map but not plans or events, and an ACL judges a
        # declaration by its key, so `**` would show nothing and these show what they may.
        self.tap = BusTap(settings, view.fleet, [
            k.robot_state(), k.robot_plan(), k.robot_events(), k.order_status(),
            k.fleet_status(), k.map()], [k.robot_alive(), k.dispatcher_alive()],
            plan_history=True)
        self._plans = Once()

    def open(self) -> None:
        self.tap.open()

    def pump(self) -> int:
        """Fold what has arrived into the view (latest state per robot); returns how many."""
        batch = self.tap.drain(0.0)
        skip = superseded_states(batch)
        for i, (kind, key, payload, _) in enumerate(batch):
            if i in skip or (kind == PUT and key.endswith("/plan")
                             and self._plans.again(key, payload)):
                continue
            try:
                if kind == PUT:
                    self.view.apply(key, payload)
                else:
                    self.view.apply_token(key, kind == ALIVE)
            except Exception:  # noqa: BLE001 - no payload may stop the dashboard
                self.view.dropped["failed"] += 1
        if self.view.map_json is None and self.tap.map_overdue():
            try:
                self.tap.ask_map()
            except Exception:  # noqa: BLE001 - a session in trouble: ask again later
                pass
        return len(batch)

    def dropped_by_queue(self) -> int:
        return self.tap.dropped()

    def close(self) -> None:
        self.tap.close()


__all__ = ["Bridge"]
