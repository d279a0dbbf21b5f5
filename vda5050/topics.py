"""MQTT topics `uagv/v2/<manufacturer>/<serialNumber>/<topic>` (6.3) and message headers (6.4).

The header stamp is pure: the caller passes the time, and each `HeaderStamper` counts
`headerId` per topic for one AGV (incremented with every message sent on that topic).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from datetime import UTC, datetime
from enum import StrEnum
from typing import TypedDict

from vda5050.errors import TopicError, VdaDecodeError
from vda5050.messages.common import UINT32_MAX, VERSION

INTERFACE = "uagv"
MAJOR_VERSION = "v" + VERSION.split(".")[0]
# 6.3: the serial number's characters; no level may hold `/`, `$` (broker topics) or
# an MQTT wildcard.
_SERIAL = re.compile(r"^[A-Za-z0-9_.:-]+$")
_FORBIDDEN = set("/$+#\0")


class Topic(StrEnum):
    ORDER = "order"
    INSTANT_ACTIONS = "instantActions"
    STATE = "state"
    VISUALIZATION = "visualization"
    CONNECTION = "connection"
    FACTSHEET = "factsheet"


@dataclass(frozen=True)
class TopicName:
    manufacturer: str
    serial_number: str
    topic: Topic
    interface: str = INTERFACE
    major_version: str = MAJOR_VERSION

    def __str__(self) -> str:
        return "/".join((self.interface, self.major_version, self.manufacturer,
                         self.serial_number, self.topic.value))


def _level(value: str, what: str) -> str:
    if not value or _FORBIDDEN & set(value):
        raise TopicError(f"{what} {value!r} is not a topic level (empty, or holds / $ + # or NUL)")
    return value


def check_serial(serial: str) -> str:
    if not _SERIAL.match(serial):
        raise TopicError(f"serialNumber {serial!r} is not 1+ chars of [A-Za-z0-9_.:-] (6.3)")
    return serial


def topic(manufacturer: str, serial_number: str, which: Topic,
          interface: str = INTERFACE) -> str:
    """The topic one AGV's `which` messages go on."""
    _level(interface, "interfaceName")
    _level(manufacturer, "manufacturer")
    check_serial(serial_number)
    return str(TopicName(manufacturer, serial_number, which, interface))


def subscription(which: Topic, manufacturer: str = "+", interface: str = INTERFACE) -> str:
    """A filter for `which` from every AGV (of one manufacturer, or of all: `+`)."""
    _level(interface, "interfaceName")
    if manufacturer != "+":
        _level(manufacturer, "manufacturer")
    return f"{interface}/{MAJOR_VERSION}/{manufacturer}/+/{which.value}"


def parse_topic(name: str, interface: str = INTERFACE) -> TopicName:
    """Split a received topic; refuses another interface, major version or topic."""
    parts = name.split("/")
    if len(parts) != 5:
        raise TopicError(f"topic {name[:200]!r} has {len(parts)} levels, not 5 "
                         "(interfaceName/majorVersion/manufacturer/serialNumber/topic)")
    iface, major, manufacturer, serial, last = parts
    if iface != interface:
        raise TopicError(f"topic {name[:200]!r}: interface {iface!r} is not {interface!r}")
    if major != MAJOR_VERSION:
        raise TopicError(f"topic {name[:200]!r}: major version {major!r} is not "
                         f"{MAJOR_VERSION!r}")
    try:
        which = Topic(last)
    except ValueError:
        raise TopicError(f"topic {name[:200]!r}: {last!r} is not a VDA 5050 topic") from None
    _level(manufacturer, "manufacturer")
    check_serial(serial)
    return TopicName(manufacturer, serial, which, iface, major)


def timestamp(now: datetime) -> str:
    """ISO 8601 UTC with milliseconds: `2017-04-15T11:40:03.120Z` (6.4)."""
    if now.tzinfo is None:
        raise ValueError("timestamp: a naive datetime has no time zone; pass an aware one")
    utc = now.astimezone(UTC)
    return utc.strftime("%Y-%m-%dT%H:%M:%S.") + f"{utc.microsecond // 1000:03d}Z"


def parse_timestamp(text: str) -> datetime:
    """A header timestamp as an aware datetime (the models check its shape)."""
    try:
        dt = datetime.fromisoformat(text.replace("z", "Z"))
    except ValueError:
        raise VdaDecodeError("timestamp", [f"{text[:60]!r} is not ISO 8601"]) from None
    if dt.tzinfo is None:
        raise VdaDecodeError("timestamp", [f"{text[:60]!r} has no time zone"])
    return dt


class HeaderDict(TypedDict):
    headerId: int
    timestamp: str
    version: str
    manufacturer: str
    serialNumber: str


@dataclass(frozen=True)
class HeaderFields:
    """The five header fields, to splat into a message: `Order(**h.fields(), ...)`."""

    headerId: int
    timestamp: str
    manufacturer: str
    serialNumber: str
    version: str = VERSION

    def fields(self) -> HeaderDict:
        return {"headerId": self.headerId, "timestamp": self.timestamp,
                "version": self.version, "manufacturer": self.manufacturer,
                "serialNumber": self.serialNumber}


@dataclass
class HeaderStamper:
    """Headers for one AGV: `headerId` counts from 0 per topic, wrapping at uint32."""

    manufacturer: str
    serial_number: str
    _next: dict[Topic, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _level(self.manufacturer, "manufacturer")
        check_serial(self.serial_number)

    def stamp(self, which: Topic, now: datetime) -> HeaderFields:
        n = self._next.get(which, 0)
        self._next[which] = 0 if n == UINT32_MAX else n + 1
        return HeaderFields(n, timestamp(now), self.manufacturer, self.serial_number)


__all__ = [
    "INTERFACE", "MAJOR_VERSION", "HeaderDict", "HeaderFields", "HeaderStamper", "Topic",
    "TopicName", "check_serial", "parse_timestamp", "parse_topic", "subscription", "timestamp",
    "topic",
]
