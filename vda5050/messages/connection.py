"""The `connection` message: retained, with `CONNECTIONBROKEN` as the last will (6.14)."""

from __future__ import annotations

from enum import StrEnum

from vda5050.messages.common import Header


class ConnectionState(StrEnum):
    ONLINE = "ONLINE"
    OFFLINE = "OFFLINE"
    CONNECTIONBROKEN = "CONNECTIONBROKEN"


class Connection(Header):
    max_payload_bytes = 16 * 1024

    connectionState: ConnectionState


__all__ = ["Connection", "ConnectionState"]
