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


def pytest_sessionstart(session: pytest.Session) -> None:
    """Compile (or load) the planner's numba kernels once, before any test runs.

    numba caches compiled code on disk; on a fresh clone the first process to plan
    compiles for tens of seconds. Doing it here keeps that out of the start-up
    timeouts of the dispatchers that end-to-end tests spawn.
    """
    from dispatcher.scheduler import warm_up
    from planner.mapgen import generate_warehouse
    from planner.roadmap import build_roadmap
    from planner.seq import warm_up as warm_seq
    from schemas.config import Footprint, Kinematics
    from schemas.mapspec import RoadmapSpec, WarehouseMapSpec

    warm_seq()
    roadmap = build_roadmap(generate_warehouse(WarehouseMapSpec()), Footprint(), RoadmapSpec())
    warm_up(roadmap, Kinematics(), Footprint())
