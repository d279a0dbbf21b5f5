"""Zenoh session settings every antfleet process shares (pure: no zenoh import).

Multicast scouting is off and endpoints are explicit (as rmw_zenoh does);
robots and clients run in `client` mode so the router sees all traffic.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Literal

Mode = Literal["router", "peer", "client"]
LEASE_MS = 2000  # a frozen process's liveliness token drops after about this long
# Wall seconds a received stamp may be ahead of the receiver's clock (skew and latency).
# In wall terms, so the limit does not shrink to nothing as the speed factor grows.
FUTURE_STAMP_WALL_S = 0.5
# Zenoh reassembles messages up to 1 GiB per link by default; antfleet's largest is the
# map (8 MiB), so every session bounds it a little above that (the router does too).
MAX_MESSAGE_SIZE = 10 * 1024 * 1024
# The links' transmission queues stay at zenoh's defaults (2 data batches; a droppable
# message dropped after 1 ms of a full queue). A deeper queue with a 20 ms wait was
# tried against lost states at 200 robots and made everything worse: a router waits
# that long per message for its slowest subscriber, so one busy recorder held every
# robot's traffic (benchmarks/fleet_load.py, 200 robots, 120 s: states lost 57 ->
# 14,943, reply p99 110 -> 660 ms).


@dataclass(frozen=True)
class SessionSettings:
    mode: Mode = "client"
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    config_file: str | None = None
    extra: dict[str, object] = field(default_factory=dict)
    # A client that must fail fast gives up opening after this long with no router;
    # None keeps trying for ever (services, which wait for their router).
    connect_timeout_s: float | None = None

    def entries(self) -> list[tuple[str, str]]:
        """(path, json5 value) pairs to insert into a zenoh.Config."""
        out: list[tuple[str, str]] = [
            ("mode", json.dumps(self.mode)),
            ("scouting/multicast/enabled", "false"),
            ("timestamping/enabled", "true"),
            ("transport/link/tx/lease", str(LEASE_MS)),
            ("transport/link/tx/keep_alive", "4"),
        ]
        if not self.config_file:  # a file (TLS, ACL) decides its own bound
            out.append(("transport/link/rx/max_message_size", str(MAX_MESSAGE_SIZE)))
        if self.connect:
            out.append(("connect/endpoints", json.dumps(list(self.connect))))
        if self.connect_timeout_s is not None:
            out.append(("connect/timeout_ms", str(max(1, round(self.connect_timeout_s * 1000)))))
            out.append(("connect/exit_on_failure", "true"))
        elif self.connect and not self.config_file:
            # Keep retrying so a restarted router is found again (a file decides itself).
            out.append(("connect/timeout_ms", "-1" if self.mode == "client" else "0"))
        if self.listen:
            out.append(("listen/endpoints", json.dumps(list(self.listen))))
        for path, value in self.extra.items():
            out.append((path, json.dumps(value)))
        return out


__all__ = ["FUTURE_STAMP_WALL_S", "LEASE_MS", "MAX_MESSAGE_SIZE", "Mode", "SessionSettings"]

