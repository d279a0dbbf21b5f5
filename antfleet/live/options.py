"""`antfleet live`'s options, limits and listen address."""

from __future__ import annotations

import socket
from dataclasses import dataclass

from schemas.config import FleetConfig
from schemas.transport import SessionSettings

DEFAULT_LISTEN = "127.0.0.1:8765"  # Foxglove's and Lichtblick's default WebSocket URL
REPLAY_PERIOD_S = 2.0
MAX_MESSAGE_BYTES = 1024 * 1024
"""Larger messages are not sent (their channel is still advertised): a 5,000-waypoint plan
is ~0.6 MB as poses; beyond is junk a viewer cannot use."""
MAX_MAP_BYTES = 8 * 1024 * 1024  # the map, the contract's largest message (as its model says)
BACKLOG = 256
"""Messages the SDK queues per client (its default 1,024); a slow client loses the oldest.
With the size caps this bounds what a stalled viewer can make the server hold."""
POLL_S = 0.05


class LiveError(Exception):
    """The live server cannot start: a bad --listen, or the address is taken."""


@dataclass(frozen=True)
class LiveOptions:
    settings: SessionSettings
    fleet: str = "default"
    listen: str = DEFAULT_LISTEN
    config: FleetConfig | None = None


@dataclass
class LiveStats:
    samples: int = 0
    sent: int = 0
    skipped_states: int = 0  # older states of a robot in a batch that held a newer one
    too_large: int = 0  # over MAX_MESSAGE_BYTES (maps: MAX_MAP_BYTES), not sent
    failed: int = 0


def parse_listen(text: str) -> tuple[str, int]:
    """`HOST:PORT` (IPv6 in brackets); LiveError naming the value."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or int(port) > 65535:
        raise LiveError(f"--listen {text!r}: expected HOST:PORT, e.g. {DEFAULT_LISTEN}")
    return host.strip("[]"), int(port)


def check_listen_free(listen: str) -> None:
    """LiveError unless `listen` can be bound now (for `up --live`, before it starts)."""
    host, port = parse_listen(listen)
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as exc:
            raise LiveError(f"cannot listen on {listen}: {exc.strerror} (another live "
                            "server? pick another with --live HOST:PORT)") from None


def ws_url(host: str, port: int) -> str:
    return f"ws://[{host}]:{port}" if ":" in host else f"ws://{host}:{port}"
