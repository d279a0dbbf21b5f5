"""VROOM (pyvroom) as a second peer beside PyVRP in the VRPTW and TSPTW benches.

VROOM takes no time budget: it runs a fixed amount of search set by an
exploration level (1..5, default and maximum 5) and a thread count. The benches
run it with one thread (this machine has 2 shared cores, and PyVRP and our ACO
each use one) at exploration level 5, to the end of its search, and report its
wall time. Its ``timeout`` is a hard stop, not a budget: with the bench's time
limit as timeout (--vroom-cap) a search cut short can leave jobs unassigned.
VROOM is deterministic, so the bench's seed does not reach it.

The caller gives integer matrices and times, scaled as for PyVRP. The routes
VROOM returns are checked by the caller with our own evaluator, not taken from
VROOM's summary; jobs VROOM leaves unassigned are reported.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from datetime import timedelta
from importlib.metadata import PackageNotFoundError, version

import numpy as np

EXPLORATION = 5
THREADS = 1


@dataclass(frozen=True)
class VroomRun:
    routes: list[list[int]]  # one list of node indices per vehicle, depot left out
    unassigned: list[int] = field(default_factory=list)  # node indices VROOM did not serve
    cost: int = 0  # VROOM's own summary cost, in the caller's integer units
    seconds: float = 0.0  # wall time of solve() alone


def vroom_version() -> str | None:
    """The installed pyvroom version, or None when it is not importable."""
    try:
        import vroom  # noqa: F401
    except ImportError:
        return None
    try:
        return version("pyvroom")
    except PackageNotFoundError:
        return "unknown"


def solve_vroom(
    travel: np.ndarray,
    *,
    earliest: np.ndarray,
    latest: np.ndarray,
    service: np.ndarray | None = None,
    demand: np.ndarray | None = None,
    capacity: int | None = None,
    vehicles: int = 1,
    timeout: float | None = None,
    exploration: int = EXPLORATION,
    threads: int = THREADS,
) -> VroomRun | None:
    """VROOM on integer data; node 0 is the depot (start and end), nodes 1..n-1 the jobs.

    ``travel`` is both the duration and the cost matrix (distance objective, no
    fixed cost per vehicle). ``earliest``/``latest`` are the service-start
    windows of the nodes, the depot's the vehicles' working window. Returns None
    when pyvroom is not importable.
    """
    try:
        import vroom
    except ImportError:
        return None
    n = int(travel.shape[0])
    mat = np.ascontiguousarray(travel, dtype=np.uint32)
    inp = vroom.Input()
    inp.set_durations_matrix("car", mat)
    inp.set_costs_matrix("car", mat)
    load = [] if capacity is None else [int(capacity)]
    tw0 = vroom.TimeWindow(int(earliest[0]), int(latest[0]))
    inp.add_vehicle(
        [vroom.Vehicle(k, start=0, end=0, capacity=load, time_window=tw0) for k in range(vehicles)]
    )
    inp.add_job(
        [
            vroom.Job(
                i,
                location=i,
                default_service=0 if service is None else int(service[i]),
                delivery=[] if demand is None else [int(demand[i])],
                time_windows=[vroom.TimeWindow(int(earliest[i]), int(latest[i]))],
            )
            for i in range(1, n)
        ]
    )
    t0 = time.perf_counter()
    sol = inp.solve(
        exploration_level=exploration,
        nb_threads=threads,
        timeout=None if timeout is None else timedelta(seconds=timeout),
    )
    secs = time.perf_counter() - t0
    out = sol.to_dict()
    routes: list[list[int]] = [[] for _ in range(vehicles)]
    for r in out.get("routes", []):
        routes[int(r["vehicle"])] = [
            int(s["location_index"]) for s in r["steps"] if s["type"] == "job"
        ]
    unassigned = sorted(int(u["id"]) for u in out.get("unassigned", []))
    return VroomRun(
        routes=routes, unassigned=unassigned, cost=int(out["summary"]["cost"]), seconds=secs
    )
