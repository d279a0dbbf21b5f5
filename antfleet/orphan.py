"""A child of `antfleet up` or `demo` never outlives its launcher.

The launcher starts its children in their own sessions (so a Ctrl-C in the
terminal reaches only the launcher, which then stops them in order). That also
means nothing stops them when the launcher is SIGKILLed. So each child asks the
kernel for a signal when its parent dies (Linux `PR_SET_PDEATHSIG`), or, where
that is missing, watches its parent's pid. The signal is SIGUSR2, which
`antfleet.signals` takes as an orderly stop (the MCAP is finalised and the
journal flushed) but never as the "second signal" that forces an exit: the kernel
sends the parent-death signal once per thread of the parent as they die.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys
import threading
import time

PARENT_ENV = "ANTFLEET_PARENT_PID"
PARENT_GONE = signal.SIGUSR2
_PR_SET_PDEATHSIG = 1


def child_env(env: dict[str, str]) -> dict[str, str]:
    """`env` for a child that must die with this process."""
    return {**env, PARENT_ENV: str(os.getpid())}


def guard_parent() -> None:
    """If started by a launcher, stop (PARENT_GONE to self) when the launcher is gone.

    The variable is removed at once so this process's own children do not take it
    for theirs."""
    raw = os.environ.pop(PARENT_ENV, None)
    if not raw or not raw.isdigit():
        return
    parent = int(raw)
    if not _pdeathsig():
        threading.Thread(target=_watch, args=(parent,), name="parent-watch",
                         daemon=True).start()
    if os.getppid() != parent:  # it died before we could ask to be told
        os.kill(os.getpid(), PARENT_GONE)


def _pdeathsig() -> bool:
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return int(libc.prctl(_PR_SET_PDEATHSIG, int(PARENT_GONE), 0, 0, 0)) == 0
    except (OSError, AttributeError):
        return False


def _watch(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(0.5)
    os.kill(os.getpid(), PARENT_GONE)


__all__ = ["PARENT_ENV", "PARENT_GONE", "child_env", "guard_parent"]
