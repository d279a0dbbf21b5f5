"""`antfleet up` owns its fleet: one per port, children die with it, a dead service stops it."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from tests.procs import endpoint, free_port, spawn, stop, wait_for

pytestmark = pytest.mark.e2e

# Readiness includes the planner's warm-up in the dispatcher's worker: seconds on a warm
# cache, much more on a loaded machine; the test only needs the fleet up at some point.
READY_S = 180.0
# After SIGKILL of `up` each child gets the parent-death signal at once and runs its
# orderly stop; the bound for "nothing left" is 5 s.
ORPHANS_GONE_S = 5.0


def _up(tmp: Path, ep: str, name: str, *extra: str) -> tuple[subprocess.Popen[bytes], Path]:
    log = tmp / f"{name}.log"
    proc = spawn(["up", "--robots", "1", "--speed", "10", "--listen", ep, "--quiet",
                  "--run-dir", str(tmp / name), *extra], log)
    return proc, log


def _ready(proc: subprocess.Popen[bytes], log: Path) -> None:
    def up() -> bool:
        assert proc.poll() is None, log.read_text()
        return "fleet ready" in log.read_text()

    wait_for(up, READY_S, "antfleet up to report the fleet ready", period=0.2)


def _children(pid: int) -> list[int]:
    """Processes whose command line says they were started by that `up` (its run dir)."""
    return [int(p) for p in os.listdir("/proc") if p.isdigit() and _is_child(int(p), pid)]


def _is_child(p: int, pid: int) -> bool:
    try:
        env = Path(f"/proc/{p}/environ").read_bytes()
        stat = Path(f"/proc/{p}/stat").read_text()
    except OSError:
        return False
    # Children clear ANTFLEET_PARENT_PID from their own environ copy, but /proc shows the
    # environment they were started with; a zombie has none left.
    return f"ANTFLEET_PARENT_PID={pid}".encode() in env and ") Z " not in stat


@pytest.mark.skipif(not Path("/proc").exists(), reason="needs /proc to find the children")
def test_second_up_on_a_taken_port_refuses(tmp_path: Path) -> None:
    """The second `up` on one port starts nothing and says what to do instead."""
    ep = endpoint(free_port())
    first, log = _up(tmp_path, ep, "first")
    try:
        _ready(first, log)
        second, log2 = _up(tmp_path, ep, "second")
        code = second.wait(60)
        text = log2.read_text()
        assert code == 1, text
        assert "already in use" in text and "--connect" in text and "--listen" in text, text
        assert _children(second.pid) == []
        assert first.poll() is None  # the first fleet is untouched
    finally:
        assert stop(first, signal.SIGINT, timeout=60) == 0, log.read_text()


@pytest.mark.skipif(not Path("/proc").exists(), reason="needs /proc to find the children")
def test_sigkill_of_up_leaves_no_child(tmp_path: Path) -> None:
    """SIGKILL of `up`: router, dispatcher and agents are all gone within 5 s."""
    ep = endpoint(free_port())
    up, log = _up(tmp_path, ep, "killed")
    try:
        _ready(up, log)
        kids = _children(up.pid)
        assert len(kids) >= 3, kids  # router, dispatcher, one agent
        up.kill()
        up.wait(10)
        t0 = time.monotonic()
        wait_for(lambda: _children(up.pid) == [], ORPHANS_GONE_S,
                 f"the children of a killed up to exit (left: {_children(up.pid)})")
        assert time.monotonic() - t0 <= ORPHANS_GONE_S
    finally:
        for p in _children(up.pid):
            os.kill(p, signal.SIGKILL)


@pytest.mark.skipif(not Path("/proc").exists(), reason="needs /proc to find the children")
def test_dead_dispatcher_stops_up(tmp_path: Path) -> None:
    """The dispatcher dies: `up` says so, with its log, and stops the rest."""
    ep = endpoint(free_port())
    up, log = _up(tmp_path, ep, "lost")
    try:
        _ready(up, log)
        run = tmp_path / "lost"
        dispatcher = [p for p in _children(up.pid)
                      if b"dispatcher" in Path(f"/proc/{p}/cmdline").read_bytes()]
        assert dispatcher
        os.kill(dispatcher[0], signal.SIGKILL)
        code = up.wait(90)
        text = log.read_text()
        assert code == 1, text
        assert "child dispatcher died" in text and str(run / "dispatcher.log") in text, text
        assert "stopping" in text
        assert _children(up.pid) == []
    finally:
        stop(up, signal.SIGKILL)
