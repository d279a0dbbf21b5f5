"""Real processes and free loopback ports for end-to-end tests."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from antfleet.orphan import child_env

REPO = Path(__file__).resolve().parents[1]

# A fleet's processes are up (its dispatcher sees every robot alive) within this many
# wall seconds. A failure timeout only: start-up took 10-30 s with the load average at
# 10-16 on 2 cores (imports and the numba cache loading in every process), over 40 s once,
# and more than 120 s for eight robots with the load average at 20-27.
START_WALL_S = 240.0


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def spawn(
    args: Sequence[str], log: Path, env: dict[str, str] | None = None
) -> subprocess.Popen[bytes]:
    """Start `python -m antfleet ARGS` with output to `log`. The child stops when this
    test process dies (`antfleet.orphan`), so a killed or timed-out run leaves no fleet
    behind on the machine."""
    full_env = child_env({**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})})
    fh = open(log, "wb")  # noqa: SIM115 - closed when the process is stopped
    return subprocess.Popen([sys.executable, "-m", "antfleet", *args], stdout=fh,
                            stderr=subprocess.STDOUT, cwd=REPO, env=full_env)


def stop(proc: subprocess.Popen[bytes], sig: int = signal.SIGINT, timeout: float = 10.0) -> int:
    """Signal a process and wait; kill it if it does not exit in time. Returns its exit code."""
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
    return int(proc.returncode)


def wait_for(pred: Callable[[], bool], timeout: float, what: str, period: float = 0.05) -> None:
    """Poll `pred` until true or fail the test naming `what`."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return
        time.sleep(period)
    raise AssertionError(f"timed out after {timeout:g}s waiting for {what}")


def wait_live_robots(client: Any, count: int, timeout: float, what: str) -> None:
    """Until `client` (a FleetClient) gets a fleet status with `count` robots alive; a
    dispatcher still starting (no answer, or an error) is waited for too."""
    def ready() -> bool:
        try:
            st = client.fleet_status(timeout=1.0)
        except Exception:  # noqa: BLE001 - dispatcher still starting
            return False
        return sum(r.alive for r in st.robots) == count

    wait_for(ready, timeout, what)


def wait_port(port: int, timeout: float = 10.0) -> None:
    def listening() -> bool:
        with socket.socket() as s:
            return s.connect_ex(("127.0.0.1", port)) == 0

    wait_for(listening, timeout, f"port {port} to listen")


def write_fast_fleet(tmp: Path, fleet: str, n_robots: int, speed: float) -> Path:
    """A fleet config for end-to-end tests: robots at the docks, a planner cut short.

    Written as JSON (the launcher's format) into `tmp`; returns its path.
    """
    from schemas.config import (
        AcoConfig,
        DispatcherConfig,
        FleetConfig,
        PlannerConfig,
        RobotConfig,
    )

    cfg = FleetConfig(
        fleet=fleet, speed=speed,
        robots=[RobotConfig(robot_id=f"r{i + 1}", start=f"dock{i + 1}") for i in range(n_robots)],
        planner=PlannerConfig(aco=AcoConfig(time_limit_s=0.1, no_improvement=50)),
        dispatcher=DispatcherConfig(planning_tick_s=0.1, behind_threshold_s=4.0))
    path = tmp / "fleet.json"
    path.write_text(cfg.model_dump_json())
    return path
