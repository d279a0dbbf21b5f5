"""The embedded router carries traffic between two client sessions."""

from __future__ import annotations

import threading

from fleetbus import open_session
from schemas.transport import SessionSettings


def test_router_relays_between_clients(router: str) -> None:
    """A put from one client reaches a subscriber on another, through the router only."""
    got = threading.Event()
    with open_session(SessionSettings(connect=(router,))) as a, \
            open_session(SessionSettings(connect=(router,))) as b:
        sub = b.declare_subscriber("antfleet/test/x", lambda s: got.set())
        for _ in range(50):
            a.put("antfleet/test/x", b"hi")
            if got.wait(0.1):
                break
        sub.undeclare()
    assert got.is_set()
