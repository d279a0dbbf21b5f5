"""Fault injection for tests and demos: `slowdown=0.5,stall=12:5,crash=30,drop_state=0.1`.

Times are fleet seconds. `stall` may be given more than once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from robot_agent.errors import FaultSpecError

KNOWN = ("slowdown", "stall", "crash", "drop_state")


@dataclass(frozen=True)
class Stall:
    """No motion from fleet time `start` for `duration` seconds."""

    start: float
    duration: float

    @property
    def end(self) -> float:
        return self.start + self.duration


@dataclass(frozen=True)
class Faults:
    """Injected faults; the default is a healthy robot."""

    slowdown: float = 1.0
    stalls: tuple[Stall, ...] = ()
    crash_at: float | None = None
    drop_state: float = 0.0

    def stall_at(self, t: float) -> Stall | None:
        """The stall in force at fleet time `t`, if any."""
        for s in self.stalls:
            if s.start <= t < s.end:
                return s
        return None


def _number(item: str, text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise FaultSpecError(f"fault item {item!r}: {what} {text!r} is not a number") from None
    if not math.isfinite(value):
        raise FaultSpecError(f"fault item {item!r}: {what} {text!r} is not finite")
    return value


def parse_faults(spec: str | None) -> Faults:
    """Parse a comma-separated fault spec; errors name the offending item."""
    if spec is None or not spec.strip():
        return Faults()
    slowdown, crash_at, drop = 1.0, None, 0.0
    stalls: list[Stall] = []
    seen: set[str] = set()
    for raw in spec.split(","):
        item = raw.strip()
        if not item:
            raise FaultSpecError(f"fault spec {spec!r} has an empty item")
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep:
            raise FaultSpecError(f"fault item {item!r}: expected NAME=VALUE, NAME one of {KNOWN}")
        if name not in KNOWN:
            raise FaultSpecError(f"fault item {item!r}: unknown fault {name!r} (known: {KNOWN})")
        if name != "stall" and name in seen:
            raise FaultSpecError(f"fault item {item!r}: {name} given more than once")
        seen.add(name)
        if name == "slowdown":
            slowdown = _number(item, value, "factor")
            if not 0.0 < slowdown <= 10.0:
                raise FaultSpecError(f"fault item {item!r}: factor must be in (0, 10]")
        elif name == "stall":
            t, colon, d = value.partition(":")
            if not colon:
                raise FaultSpecError(f"fault item {item!r}: expected stall=T:D (start:duration)")
            start, duration = _number(item, t, "start"), _number(item, d, "duration")
            if start < 0 or duration <= 0:
                raise FaultSpecError(f"fault item {item!r}: need start >= 0 and duration > 0")
            stalls.append(Stall(start, duration))
        elif name == "crash":
            crash_at = _number(item, value, "time")
            if crash_at < 0:
                raise FaultSpecError(f"fault item {item!r}: time must be >= 0")
        else:
            drop = _number(item, value, "fraction")
            if not 0.0 <= drop < 1.0:
                raise FaultSpecError(f"fault item {item!r}: fraction must be in [0, 1)")
    return Faults(slowdown=slowdown, stalls=tuple(sorted(stalls, key=lambda s: s.start)),
                  crash_at=crash_at, drop_state=drop)


__all__ = ["Faults", "Stall", "parse_faults"]
