"""Turn SIGINT/SIGTERM/SIGHUP into a threading.Event so every process shuts down the same way.

The first signal asks for an orderly stop (MCAP finalised, journal flushed). Two
things bound it: a watchdog exits if the orderly stop has not finished `grace_s`
after the first signal, and a second signal exits at once. The second signal is
seen by the watchdog thread through the interpreter's wakeup fd (written by the C
handler the moment a signal arrives), not by a Python handler: those run only
when the main thread is back in Python, and a main thread stuck in native code
(closing a zenoh session can block when its router has died) would never run one.
An MCAP left unfinished that way is readable after `antfleet log recover`.
"""

from __future__ import annotations

import os
import select
import signal
import sys
import threading
import time

from antfleet.orphan import PARENT_GONE

GRACE_S = 30.0
# When the parent died (PARENT_GONE) nobody waits for an orderly stop, and nothing may
# outlive its parent by more than 5 s: the grace is this, not GRACE_S. An agent whose
# router went down with the parent was seen stuck in its stop for longer than 5 s
# (about 1 run in 8 of tests/e2e/test_up_owns_fleet.py).
ORPHAN_GRACE_S = 3.0
# SIGHUP too: a closed terminal must stop a fleet in order, not orphan it.
STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP")
                     if hasattr(signal, n))
FORCED_EXIT = 4  # a watchdog or second-signal exit: the shutdown did not finish


def _force(why: str) -> None:
    print(f"antfleet: {why}; exiting without finishing the shutdown", file=sys.stderr,
          flush=True)
    os._exit(FORCED_EXIT)


def stop_event(grace_s: float | None = GRACE_S) -> threading.Event:
    """An event set on SIGINT, SIGTERM or SIGHUP (install from the main thread).

    `grace_s=None` turns the watchdog and the second-signal exit off: for a
    supervisor that bounds its children's shutdown itself, which a forced exit
    would leave orphaned."""
    ev = threading.Event()

    def _handler(signum: int, frame: object) -> None:
        # Only Event.set (and a disposition) here: a handler runs between two bytecodes.
        if signum == PARENT_GONE:
            # The kernel repeats it per dying parent thread; at exit Python would restore
            # the default action (terminate) for a late repeat, but leaves an ignore alone.
            signal.signal(PARENT_GONE, signal.SIG_IGN)
        ev.set()

    for sig in (*STOP_SIGNALS, PARENT_GONE):
        signal.signal(sig, _handler)
    if grace_s is not None:
        r, w = os.pipe()
        os.set_blocking(w, False)
        signal.set_wakeup_fd(w, warn_on_full_buffer=False)
        threading.Thread(target=_watchdog, args=(r, ev, grace_s), name="shutdown-watchdog",
                         daemon=True).start()
    return ev


def _watchdog(fd: int, ev: threading.Event, grace_s: float) -> None:
    """Read signal numbers off the wakeup fd: the second stop signal, or the grace, forces."""
    if hasattr(signal, "pthread_sigmask"):
        # Leave the signals to the main thread: one delivered to this thread would not
        # wake a main thread blocked in a wait.
        signal.pthread_sigmask(signal.SIG_BLOCK, {*STOP_SIGNALS, PARENT_GONE})
    stops = 0
    deadline: float | None = None
    allowed = grace_s
    while True:
        left = None if deadline is None else max(0.0, deadline - time.monotonic())
        ready, _, _ = select.select([fd], [], [], left)
        if not ready:
            _force(f"shutdown still not finished {allowed:g} s after the stop signal")
        for signum in os.read(fd, 64):
            if signum == PARENT_GONE:
                # The kernel repeats it once per dying parent thread: a stop, never a force.
                ev.set()
                stops = max(stops, 1)
                if allowed > ORPHAN_GRACE_S:
                    allowed = ORPHAN_GRACE_S
                    soon = time.monotonic() + allowed
                    deadline = soon if deadline is None else min(deadline, soon)
            elif signum in STOP_SIGNALS:
                stops += 1
                ev.set()
                if stops >= 2:
                    _force(f"second {signal.Signals(signum).name}")
            else:
                continue
            if deadline is None:
                deadline = time.monotonic() + allowed
