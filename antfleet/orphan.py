"""A child of `antfleet up` or `demo` never outlives its launcher.

The launcher starts its children in their own sessions (so a Ctrl-C in the
terminal reaches only the launcher, which then stops them in order). That also
means nothing stops them when the launcher is SIGKILLed. So each child asks the
kernel for a signal when its parent dies (Linux `PR_SET_PDEATHSIG`), or, where
that is missing, watches its parent's pid. The signal is SIGUSR2, which
`antfleet.signals` takes as an orderly stop (the MCAP is finalised and the
journal flushed) but never as the "second signal" that forces an exit: the kernel
sends the parent-death signal once per thread of the parent as they die.

A foreign child (etcd, a broker: no Python of ours inside) cannot call `guard_parent`;
`die_with_parent(sig)` is a `preexec_fn` that asks the kernel for `sig` (SIGTERM by
default, the stop such programs know; etcd members take SIGKILL, `antfleet.etcd_local`
says why) between fork and exec: PR_SET_PDEATHSIG survives exec.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys
import threading
import time
from collections.abc import Callable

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


def die_with_parent(sig: int = signal.SIGTERM) -> Callable[[], None] | None:
    """A `preexec_fn` for `subprocess.Popen`: the child gets `sig` when this process dies.

    Linux only (None elsewhere: nothing guards the child). Caveat: the kernel sends the
    signal when the *thread* that forked the child ends, not the process; so start such
    children from a thread that lives as long as the process (the main thread). libc is
    looked up here, before the fork: the child only makes the one call, then checks that
    its parent did not die before it asked (it would then never be told)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        prctl = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    parent = os.getpid()

    def preexec() -> None:
        prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
        if os.getppid() != parent:
            os.kill(os.getpid(), sig)

    return preexec


def _watch(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(0.5)
    os.kill(os.getpid(), PARENT_GONE)


__all__ = ["PARENT_ENV", "PARENT_GONE", "child_env", "die_with_parent", "guard_parent"]
