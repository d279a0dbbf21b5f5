"""The shutdown signal handling: an orderly stop, bounded by a watchdog and a second signal."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time

from antfleet.signals import FORCED_EXIT

# A process whose orderly stop never finishes: blocked for good in a wait that never
# returns to Python (as one stuck in native code closing a zenoh session).
STUCK = """
import sys, threading
from antfleet.signals import stop_event
ev = stop_event(grace_s={grace})
print("ready", flush=True)
ev.wait()
print("stopping", flush=True)
threading.Event().wait()  # the stop hangs
"""

# A stop that loops without end but keeps coming back to Python (a retry loop, a
# join with a timeout), where a signal handler can run.
LOOPING = """
import sys, time
from antfleet.signals import stop_event
ev = stop_event(grace_s={grace})
print("ready", flush=True)
ev.wait()
print("stopping", flush=True)
while True:
    time.sleep(0.05)
"""

CLEAN = """
from antfleet.signals import stop_event
ev = stop_event(grace_s=0.5)
print("ready", flush=True)
ev.wait()
print("stopped", flush=True)
"""


def _start(code: str) -> subprocess.Popen[str]:
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
    return proc


def test_watchdog_ends_a_stop_that_hangs() -> None:
    """SIGINT, then a stop that never finishes: out after the grace, with exit 4 and why."""
    proc = _start(STUCK.format(grace=0.5))
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=20)
    assert proc.returncode == FORCED_EXIT
    assert time.monotonic() - t0 >= 0.5
    assert "stopping" in out and "not finished 0.5 s after the stop signal" in err


def test_second_signal_exits_at_once() -> None:
    """SIGTERM twice: the second one exits without waiting for the 60 s grace.

    The process loops in Python: a main thread blocked inside native code cannot run
    a handler at all, and the watchdog (the test above) is what ends that one."""
    proc = _start(LOOPING.format(grace=60.0))
    proc.send_signal(signal.SIGTERM)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "stopping"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == FORCED_EXIT and "second SIGTERM" in err


def test_second_signal_ends_a_stop_stuck_outside_python() -> None:
    """The second SIGINT works even while the main thread never returns to Python.

    It is read off the wakeup fd by the watchdog thread, so no Python handler has to run:
    the 60 s grace does not have to pass."""
    proc = _start(STUCK.format(grace=60.0))
    proc.send_signal(signal.SIGINT)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "stopping"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == FORCED_EXIT and "second SIGINT" in err


def test_parent_death_signal_repeated_is_not_a_second_signal() -> None:
    """PARENT_GONE, as the kernel sends it once per dying parent thread, only stops."""
    from antfleet.orphan import PARENT_GONE

    proc = _start(CLEAN)
    proc.send_signal(PARENT_GONE)
    proc.send_signal(PARENT_GONE)
    out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0 and "stopped" in out and err == ""


def test_an_orphan_stop_that_hangs_ends_within_the_orphan_grace() -> None:
    """PARENT_GONE, then a stop that never finishes: out after ORPHAN_GRACE_S, not the
    60 s grace (nothing may outlive its parent by more than 5 s)."""
    from antfleet.orphan import PARENT_GONE
    from antfleet.signals import ORPHAN_GRACE_S

    proc = _start(STUCK.format(grace=60.0))
    proc.send_signal(PARENT_GONE)
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == FORCED_EXIT
    assert f"not finished {ORPHAN_GRACE_S:g} s after the stop signal" in err


def test_orderly_stop_is_not_cut_short() -> None:
    """A stop that finishes exits normally (0); the watchdog leaves with the process."""
    proc = _start(CLEAN)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0 and "stopped" in out and err == ""


def test_a_supervisor_without_grace_is_never_forced() -> None:
    """grace_s=None (antfleet up): two signals just ask for the stop; it is not forced."""
    proc = _start(STUCK.format(grace=None))
    proc.send_signal(signal.SIGINT)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "stopping"
    proc.send_signal(signal.SIGINT)
    time.sleep(1.0)
    assert proc.poll() is None  # still stopping: its own timeouts bound it, not ours
    proc.kill()
    proc.communicate(timeout=10)



def test_a_command_stopped_while_it_imports_exits_without_a_traceback() -> None:
    """A fleet stopped right after it started SIGINTs children still importing: they end
    with 130 (or 0 once their own handler is in), never with a KeyboardInterrupt
    traceback in their logs. The signal is sent when `-X importtime` shows the child
    has imported a given module, so it lands in our start-up at any load (before
    antfleet/__main__.py runs, Python's own runpy prints it: not ours to catch)."""
    from tests.procs import free_port

    def imported(line: str) -> bool:  # "import time: self | cumulative |   name"
        return line.rsplit("|", 1)[-1].strip() == after

    for after in ("antfleet.cli", "antfleet.cmd_up", "zenoh"):
        proc = subprocess.Popen(
            [sys.executable, "-X", "importtime", "-m", "antfleet", "router", "--listen",
             f"tcp/127.0.0.1:{free_port()}"], stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True)
        assert proc.stderr is not None
        watchdog = threading.Timer(120.0, proc.kill)  # the module never showing: no hang
        watchdog.start()
        seen = []
        for line in proc.stderr:
            seen.append(line)
            if imported(line):
                break
        proc.send_signal(signal.SIGINT)
        _, rest = proc.communicate(timeout=60)
        watchdog.cancel()
        err = "".join(seen) + rest
        assert any(imported(x) for x in seen), (after, err[-2000:])
        assert proc.returncode in (0, 130), (after, proc.returncode, err[-2000:])
        assert "Traceback" not in err, (after, err[-2000:])
