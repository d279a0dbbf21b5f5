"""What `antfleet live` hears: everything the recorder does, through a `BusTap`."""

from __future__ import annotations

from antfleet.tap import BusTap
from schemas.keys import FleetKeys
from schemas.transport import SessionSettings


def live_tap(settings: SessionSettings, fleet: str) -> BusTap:
    """The recorder's subscriptions (`antfleet/<fleet>/**`, liveliness with history), and
    the dispatcher's cached plans for a server started after it."""
    keys = FleetKeys(fleet)
    return BusTap(settings, fleet, [keys.all()], [keys.liveliness_all()], plan_history=True)


__all__ = ["live_tap"]
