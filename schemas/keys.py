"""Every Zenoh key expression of the bus contract, built in one place.

All keys live under `antfleet/<fleet>/`; entity ids sit at a fixed chunk so
`robots/*/state` selects every robot.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from schemas.common import ID_MAX_LENGTH, ID_PATTERN
from schemas.errors import SchemaError

ROOT = "antfleet"
DEFAULT_CLIENT = "local"  # the client id of tools that name none (one machine, no ACL)
RESERVED_CLIENT_ID = "status"  # orders/submit/status reads as order 'submit's status key
_ID = re.compile(ID_PATTERN)


def check_id(value: str, what: str = "id") -> str:
    """Return `value` if it is a valid key chunk, else raise naming `what`."""
    if not (0 < len(value) <= ID_MAX_LENGTH) or not _ID.match(value):
        raise SchemaError(
            f"{what} {value!r} is not a valid id (1-{ID_MAX_LENGTH} chars of [A-Za-z0-9_.-])"
        )
    return value


@dataclass(frozen=True)
class FleetKeys:
    """Key builders for one fleet."""

    fleet: str = "default"

    def __post_init__(self) -> None:
        check_id(self.fleet, "fleet")

    @property
    def prefix(self) -> str:
        return f"{ROOT}/{self.fleet}"

    def all(self) -> str:
        return f"{self.prefix}/**"

    def orders_submit(self, client: str | None = None) -> str:
        """`orders/submit/<client>`; the bare `orders/submit` (None) is the default client's."""
        return f"{self.prefix}/orders/submit{_client(client)}"

    def orders_cancel(self, client: str | None = None) -> str:
        """`orders/cancel/<client>`; the bare `orders/cancel` (None) is the default client's."""
        return f"{self.prefix}/orders/cancel{_client(client)}"

    def order_status(self, order_id: str = "*") -> str:
        return f"{self.prefix}/orders/{_chunk(order_id, 'order_id')}/status"

    def robot_plan(self, robot_id: str = "*") -> str:
        return f"{self.prefix}/robots/{_chunk(robot_id, 'robot_id')}/plan"

    def robot_state(self, robot_id: str = "*") -> str:
        return f"{self.prefix}/robots/{_chunk(robot_id, 'robot_id')}/state"

    def robot_events(self, robot_id: str = "*") -> str:
        return f"{self.prefix}/robots/{_chunk(robot_id, 'robot_id')}/events"

    def robot_pause(self, robot_id: str = "*") -> str:
        """`robots/<id>/pause`: the robot's own queryable for an operator's pause/resume."""
        return f"{self.prefix}/robots/{_chunk(robot_id, 'robot_id')}/pause"

    def robot_alive(self, robot_id: str = "*") -> str:
        return f"{self.prefix}/robots/{_chunk(robot_id, 'robot_id')}/alive"

    def dispatcher_alive(self) -> str:
        return f"{self.prefix}/dispatcher/alive"

    def fleet_status(self) -> str:
        return f"{self.prefix}/fleet/status"

    def map(self) -> str:
        return f"{self.prefix}/map"

    def liveliness_all(self) -> str:
        return f"{self.prefix}/**"


def _chunk(value: str, what: str) -> str:
    return value if value == "*" else check_id(value, what)


def _client(client: str | None) -> str:
    return "" if client is None else "/" + _chunk(client, "client_id")


@dataclass(frozen=True)
class ParsedKey:
    """What a concrete key names: `kind` (e.g. "robot_state") and the entity id, if any."""

    fleet: str
    kind: str
    entity: str | None = None


_PATTERNS: list[tuple[re.Pattern[str], str]] = [
    (re.compile(rf"^{ROOT}/([^/]+)/orders/submit(?:/([^/]+))?$"), "orders_submit"),
    (re.compile(rf"^{ROOT}/([^/]+)/orders/cancel(?:/([^/]+))?$"), "orders_cancel"),
    (re.compile(rf"^{ROOT}/([^/]+)/orders/([^/]+)/status$"), "order_status"),
    (re.compile(rf"^{ROOT}/([^/]+)/robots/([^/]+)/plan$"), "robot_plan"),
    (re.compile(rf"^{ROOT}/([^/]+)/robots/([^/]+)/state$"), "robot_state"),
    (re.compile(rf"^{ROOT}/([^/]+)/robots/([^/]+)/events$"), "robot_events"),
    (re.compile(rf"^{ROOT}/([^/]+)/robots/([^/]+)/pause$"), "robot_pause"),
    (re.compile(rf"^{ROOT}/([^/]+)/robots/([^/]+)/alive$"), "robot_alive"),
    (re.compile(rf"^{ROOT}/([^/]+)/dispatcher/alive$"), "dispatcher_alive"),
    (re.compile(rf"^{ROOT}/([^/]+)/fleet/status$"), "fleet_status"),
    (re.compile(rf"^{ROOT}/([^/]+)/map$"), "map"),
]


def parse_key(key: str) -> ParsedKey | None:
    """Classify a concrete key of the contract; None for keys outside it."""
    for pattern, kind in _PATTERNS:
        m = pattern.match(key)
        if m:
            entity = m.group(2) if m.lastindex and m.lastindex >= 2 else None  # client or id
            return ParsedKey(fleet=m.group(1), kind=kind, entity=entity)
    return None


def client_of(key: str) -> str | None:
    """The client a submit or cancel query's key names: the default client for the bare
    key; None when it names none validly (a wildcard, a bad id, another kind of key)."""
    parsed = parse_key(key)
    if parsed is None or parsed.kind not in ("orders_submit", "orders_cancel"):
        return None
    if parsed.entity is None:
        return DEFAULT_CLIENT
    try:
        client = check_id(parsed.entity, "client_id")
    except SchemaError:
        return None
    return None if client == RESERVED_CLIENT_ID else client


__all__ = ["DEFAULT_CLIENT", "RESERVED_CLIENT_ID", "FleetKeys", "ParsedKey", "check_id",
           "client_of", "parse_key"]
