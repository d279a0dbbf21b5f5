"""Turn SIGINT/SIGTERM into a threading.Event so every process shuts down the same way."""

from __future__ import annotations

import signal
import threading


def stop_event() -> threading.Event:
    """An event set on SIGINT or SIGTERM (install from the main thread)."""
    ev = threading.Event()

    def _handler(signum: int, frame: object) -> None:
        ev.set()

    signal.signal(signal.SIGINT, _handler)
    signal.signal(signal.SIGTERM, _handler)
    return ev
