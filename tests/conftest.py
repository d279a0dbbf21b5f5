"""Shared fixtures: a real Zenoh router on a free loopback port."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.procs import endpoint, free_port, spawn, stop, wait_port


@pytest.fixture
def router(tmp_path: Path) -> Iterator[str]:
    """A real `antfleet router` on tcp/127.0.0.1:<free port>; yields its endpoint."""
    port = free_port()
    proc = spawn(["router", "--listen", endpoint(port)], tmp_path / "router.log")
    try:
        wait_port(port)
        yield endpoint(port)
    finally:
        stop(proc)
