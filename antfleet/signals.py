"""Turn SIGINT/SIGTERM/SIGHUP into a threading.Event so every process shuts down the same way.

The first signal asks for an orderly stop (MCAP finalised, journal flushed). Two
things bound it: a watchdog exits if the orderly stop has not finished `grace_s`
after the first signal, and a second signal exits at once. Python runs signal
handlers on the main thread between bytecodes, so the second signal acts as soon as
the main thread is back in Python; a main thread stuck inside native code (closing
a zenoh session can block when its router has died) is ended by the watchdog.
Without the watchdog such a process would ignore SIGINT/SIGTERM until killed. An
MCAP left unfinished that way is readable after `antfleet log recover`.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time

from antfleet.orphan import PARENT_GONE

GRACE_S = 30.0
# SIGHUP too: a closed terminal must stop a fleet in order, not orphan it.
STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP")
                     if hasattr(signal, n))
FORCED_EXIT = 3  # what a watchdog or second-signal exit returns (not a clean stop)


def _force(why: str) -> None:
    print(f"antfleet: {why}; exiting without finishing the shutdown", file=sys.stderr,
          flush=True)
    os._exit(FORCED_EXIT)


def stop_event(grace_s: float | None = GRACE_S) -> threading.Event:
    """An event set on SIGINT or SIGTERM (install from the main thread).

    `grace_s=None` turns the watchdog and the second-signal exit off: for a
    supervisor that bounds its children's shutdown itself, which a forced exit
    would leave orphaned."""
    ev = threading.Event()

    def _watchdog() -> None:
        assert grace_s is not None
        if hasattr(signal, "pthread_sigmask"):
            # Leave the signals to the threads that can act on them: one delivered to
            # this thread would not wake a main thread blocked in a wait.
            signal.pthread_sigmask(signal.SIG_BLOCK, {*STOP_SIGNALS, PARENT_GONE})
        ev.wait()
        time.sleep(grace_s)  # a stop that finishes exits first, taking this daemon with it
        _force(f"shutdown still not finished {grace_s:g} s after the stop signal")

    def _handler(signum: int, frame: object) -> None:
        # Only Event.set and os._exit here: a handler runs between two bytecodes of
        # whatever the main thread was doing, so it must not take threading's own locks
        # (starting a thread from here could deadlock on them).
        if ev.is_set() and grace_s is not None and signum != PARENT_GONE:
            _force(f"second {signal.Signals(signum).name}")
        ev.set()

    if grace_s is not None:
        threading.Thread(target=_watchdog, name="shutdown-watchdog", daemon=True).start()
    for sig in (*STOP_SIGNALS, PARENT_GONE):
        signal.signal(sig, _handler)
    return ev
