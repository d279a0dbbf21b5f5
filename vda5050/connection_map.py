"""`connection` <-> online/offline, the robot's liveliness (6.14).

ONLINE: the AGV is connected (the bridge declares its liveliness token). OFFLINE: it
left in an orderly way; CONNECTIONBROKEN: the broker's last will, it vanished. Both
drop the token; `broken` tells them apart for the log.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from vda5050.messages.connection import Connection, ConnectionState
from vda5050.topics import HeaderFields


class Link(StrEnum):
    ONLINE = "online"
    OFFLINE = "offline"
    BROKEN = "broken"


_LINK = {ConnectionState.ONLINE: Link.ONLINE, ConnectionState.OFFLINE: Link.OFFLINE,
         ConnectionState.CONNECTIONBROKEN: Link.BROKEN}


@dataclass(frozen=True)
class LinkChange:
    manufacturer: str
    serial_number: str
    link: Link

    @property
    def alive(self) -> bool:
        return self.link is Link.ONLINE


def link_of(msg: Connection) -> LinkChange:
    return LinkChange(msg.manufacturer, msg.serialNumber, _LINK[msg.connectionState])


def connection(header: HeaderFields, state: ConnectionState) -> Connection:
    """A connection message (an AGV's ONLINE/OFFLINE, or the last will it registers)."""
    return Connection(**header.fields(), connectionState=state)


__all__ = ["Link", "LinkChange", "connection", "link_of"]
