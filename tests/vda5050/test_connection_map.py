"""connection <-> liveliness."""

from __future__ import annotations

from tests.vda5050.conftest import Check
from tests.vda5050.samples import NOW
from vda5050.connection_map import Link, connection, link_of
from vda5050.messages import Connection, ConnectionState
from vda5050.topics import HeaderStamper, Topic


def test_connection_states_map_to_liveliness(schema_valid: Check) -> None:
    st_ = HeaderStamper("KIT", "0001")
    for cs, link, alive in [(ConnectionState.ONLINE, Link.ONLINE, True),
                            (ConnectionState.OFFLINE, Link.OFFLINE, False),
                            (ConnectionState.CONNECTIONBROKEN, Link.BROKEN, False)]:
        msg = connection(st_.stamp(Topic.CONNECTION, NOW), cs)
        schema_valid("connection", msg)
        change = link_of(Connection.from_bytes(msg.to_bytes()))
        assert (change.serial_number, change.link, change.alive) == ("0001", link, alive)
