"""Wait for a launched fleet to come up, showing progress, and say who did not.

There is no fixed deadline: a cold planner compiles for a minute or more, and a
loaded machine takes longer. The wait goes on while the processes keep making
progress (the dispatcher logs its warm-up every few seconds) and fails when one
of them dies, or when nothing has moved for `stall_s`, naming the process and
the path of its log.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from antfleet.launcher import Child, FleetProcesses, LaunchError
from schemas.fleet import FleetStatus

DISPATCHER_PREFIX = "antfleet dispatcher:"
REPORT_EVERY_S = 5.0
STALL_S = 120.0  # the dispatcher logs a warm-up line every 10 s; silence this long is a hang
ROBOTS_AFTER_DISPATCHER_S = 60.0  # agents start in seconds once the bus is up


class LogTail:
    """New complete lines of a growing log file, read from where the last call stopped."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._offset = 0
        self._rest = b""

    def lines(self) -> list[str]:
        try:
            with open(self.path, "rb") as f:
                f.seek(self._offset)
                data = f.read(1 << 20)
        except OSError:
            return []
        self._offset += len(data)
        data = self._rest + data
        *done, self._rest = data.split(b"\n")
        return [line.decode(errors="replace").rstrip() for line in done]


def last_lines(path: Path, n: int = 3) -> str:
    """The last `n` non-empty lines of a log, for an error message."""
    try:
        text = path.read_bytes()[-8192:].decode(errors="replace")
    except OSError:
        return ""
    lines = [ln for ln in text.splitlines() if ln.strip()]
    return " | ".join(lines[-n:])


def died_message(child: Child) -> str:
    code = child.proc.returncode if child.proc is not None else None
    tail = last_lines(child.log_path)
    return (f"{child.name} exited (code {code}) before the fleet was ready; log "
            f"{child.log_path}" + (f": {tail}" if tail else ""))


@dataclass
class Progress:
    """What is known so far of a starting fleet."""

    dispatcher_up: bool = False  # the dispatcher logged that it serves the bus
    phase: str = "starting"
    alive: int = 0


def wait_fleet_ready(fleet: FleetProcesses, status: Callable[[float], FleetStatus | None],
                     robots: int, say: Callable[[str], None], prefix: str,
                     stall_s: float = STALL_S) -> float:
    """Block until the dispatcher reports `robots` robots alive; returns the seconds taken.

    `status(timeout)` returns the next fleet status or None. Raises LaunchError naming
    the process that died or did not come up, with its log path.
    """
    t0 = last_move = last_report = time.monotonic()
    tail = LogTail(fleet.child("dispatcher").log_path)
    prog = Progress()
    up_at: float | None = None
    while True:
        dead = fleet.died()
        if dead:
            raise LaunchError(died_message(dead[0]))
        for line in tail.lines():
            if line.startswith(DISPATCHER_PREFIX):
                last_move = time.monotonic()
                say(f"{prefix}: {line}")
                prog.phase = line[len(DISPATCHER_PREFIX):].strip()
                if line.startswith(f"{DISPATCHER_PREFIX} fleet "):
                    prog.dispatcher_up, up_at = True, time.monotonic()
        st = status(1.0)
        if st is not None:
            alive = sum(r.alive for r in st.robots)
            if alive != prog.alive:
                prog.alive, last_move = alive, time.monotonic()
            if alive >= robots:
                return time.monotonic() - t0
        now = time.monotonic()
        if up_at is not None and now - up_at > ROBOTS_AFTER_DISPATCHER_S:
            raise LaunchError(_robots_missing(fleet, st))
        if up_at is None and now - last_move > stall_s:
            log = fleet.child("dispatcher").log_path
            raise LaunchError(f"dispatcher did not come up: nothing new for {stall_s:g} s "
                              f"(last: {prog.phase}); log {log}")
        if now - last_report >= REPORT_EVERY_S:
            last_report = now
            state = "serving" if prog.dispatcher_up else prog.phase
            say(f"{prefix}: waiting for the fleet ({now - t0:.0f} s): dispatcher {state}; "
                f"robots up {prog.alive}/{robots}")


def _robots_missing(fleet: FleetProcesses, st: FleetStatus | None) -> str:
    alive = {r.robot_id for r in st.robots if r.alive} if st is not None else set()
    missing = [c for c in fleet.children
               if c.name in {r.robot_id for r in fleet.plan.config.robots} - alive]
    where = ", ".join(f"{c.name} (log {c.log_path})" for c in missing) or "?"
    return (f"robots not up {ROBOTS_AFTER_DISPATCHER_S:g} s after the dispatcher started: "
            f"{where}")


__all__ = ["LogTail", "last_lines", "wait_fleet_ready"]
