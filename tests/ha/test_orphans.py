"""No etcd outlives the process that started it: a parent SIGKILLed (pytest, `up`) takes
its etcd members with it (`antfleet.orphan.die_with_parent`, Linux's PR_SET_PDEATHSIG)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from antfleet.etcd_local import EtcdMissing, etcd_exe
from tests.procs import REPO

START_S = 60.0  # failure timeouts only: the members start in about a second idle
GONE_S = 20.0  # failure timeout: a SIGKILLed member is gone at once

# The parent: one LocalCluster member (as the tests and the benchmark start them) and the
# three members `up --ha` plans, spawned by the launcher's own code (the rest of the fleet
# left out); it prints their pids and sleeps until it is killed.
PARENT = """
import sys, time
from pathlib import Path
from antfleet.etcd_local import LocalCluster
from antfleet.launcher import FleetProcesses, LaunchPlan
from schemas.config import default_fleet

base = Path(sys.argv[1])
local = LocalCluster(base / "local", n=1)
local.start(timeout=60)
plan = LaunchPlan(config=default_fleet(1), config_path=base / "fleet.json", run_dir=base / "up",
                  endpoint="tcp/127.0.0.1:1", embedded_router=True, ha=1)
plan.run_dir.mkdir()
fleet = FleetProcesses(plan)
for child in fleet.specs():
    if child.program is not None:
        fleet._spawn(child, {}, "wb")
        fleet.children.append(child)
fleet._wait_etcd(timeout=60)
pids = [p.pid for p in local.procs.values()] + [c.proc.pid for c in fleet.children]
print(*pids, flush=True)
time.sleep(600)
"""


def _alive(pid: int) -> bool:
    """Running (a zombie that nobody reaped yet counts as gone)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, IndexError):
        return False
    return state not in ("Z", "X")


def _cmdline(pid: int) -> str:
    return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_etcd_members_die_with_a_sigkilled_parent(tmp_path: Path) -> None:
    """SIGKILL the process that started a LocalCluster member and up's three members:
    every etcd process is gone at once (the kernel kills them: antfleet.etcd_local)."""
    try:
        etcd_exe()
    except EtcdMissing as exc:
        pytest.skip(str(exc))
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    parent = subprocess.Popen([sys.executable, "-c", PARENT, str(tmp_path)], cwd=REPO, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    pids: list[int] = []
    try:
        assert parent.stdout is not None
        line = _read_line(parent, START_S)
        pids = [int(p) for p in line.split()]
        assert len(pids) == 4 and all("etcd" in _cmdline(p) for p in pids), line
        parent.kill()
        parent.wait(10)
        t0 = time.monotonic()
        while any(_alive(p) for p in pids) and time.monotonic() - t0 < GONE_S:
            time.sleep(0.05)
        print(f"etcd members gone {time.monotonic() - t0:.2f} s after their parent's SIGKILL")
        assert not [p for p in pids if _alive(p)]
    finally:
        if parent.poll() is None:
            parent.kill()
        for p in pids:  # never leave one behind, even when the test fails
            if _alive(p):
                os.kill(p, signal.SIGKILL)


def _read_line(proc: subprocess.Popen[bytes], timeout: float) -> str:
    """The parent's first line of output (its pids), or fail with what it said."""
    import selectors

    assert proc.stdout is not None
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    if not sel.select(timeout):
        raise AssertionError(f"the parent printed nothing within {timeout:g} s")
    line = proc.stdout.readline().decode(errors="replace")
    if not line.strip()[:1].isdigit():
        raise AssertionError(f"the parent failed: {line}{proc.stdout.read().decode()[-2000:]}")
    return line
