"""Solomon VRPTW files (also Gehring-Homberger), solved by the sequencing core.

Format (../shared/benchmarks/vrptw/SOURCES.md): name line, "VEHICLE", "NUMBER
CAPACITY" header, fleet size and capacity, "CUSTOMER", a column header, then one
row per node "no x y demand ready due service", row 0 the depot (its due date is
the route horizon).  Travel time = distance = Euclidean, either exact or
truncated to one decimal (floor(10 d) / 10, the convention of exact methods and
LKH-3).  The objective here is total distance only (the truncated-convention
objective); the fleet size in the file is an upper bound on routes, and the
number of routes used is reported, not minimised.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from planner.errors import ProblemError
from planner.seq.aco import solve
from planner.seq.evaluate import evaluate
from planner.seq.instance import SeqInstance
from planner.seq.stop import FirstOf, MaxIterations, MaxRuntime
from schemas.config import AcoConfig

__all__ = ["SolomonInstance", "read_solomon", "to_seq", "solve_solomon_file", "distances"]

Convention = Literal["exact", "truncated"]


@dataclass(frozen=True)
class SolomonInstance:
    name: str
    vehicles: int
    capacity: float
    ids: np.ndarray  # customer numbers as in the file, row 0 the depot
    xy: np.ndarray  # (n, 2)
    demand: np.ndarray
    ready: np.ndarray
    due: np.ndarray
    service: np.ndarray

    @property
    def n(self) -> int:
        return int(self.xy.shape[0])


def read_solomon(path: str | Path, customers: int | None = None) -> SolomonInstance:
    """Parse a Solomon-format file, keeping the depot and the first ``customers`` rows."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise ProblemError(f"{path}: cannot read ({exc})") from exc
    upper = [ln.strip().upper() for ln in lines]
    try:
        iv = upper.index("VEHICLE")
        ic = upper.index("CUSTOMER")
    except ValueError:
        raise ProblemError(f"{path}: missing the VEHICLE or CUSTOMER section header") from None
    fleet = None
    for k in range(iv + 1, ic):
        parts = lines[k].split()
        if len(parts) == 2 and all(_isnum(p) for p in parts):
            fleet = (k + 1, parts)
            break
    if fleet is None:
        raise ProblemError(f"{path}:{iv + 1}: no 'NUMBER CAPACITY' row after VEHICLE")
    lineno, (num_s, cap_s) = fleet
    vehicles = float(num_s)
    capacity = float(cap_s)
    if vehicles != int(vehicles) or vehicles < 1:
        raise ProblemError(
            f"{path}:{lineno}: vehicle NUMBER must be a positive integer, got {num_s}"
        )
    if capacity < 0:
        raise ProblemError(f"{path}:{lineno}: CAPACITY must be >= 0, got {cap_s}")
    rows: list[list[float]] = []
    for k in range(ic + 1, len(lines)):
        parts = lines[k].split()
        if not parts or not _isnum(parts[0]):
            continue  # blank line or the column header
        if len(parts) != 7 or not all(_isnum(p) for p in parts):
            raise ProblemError(
                f"{path}:{k + 1}: expected 7 numbers 'no x y demand ready due service', "
                f"got {lines[k].strip()!r}"
            )
        vals = [float(p) for p in parts]
        if vals[4] > vals[5]:
            raise ProblemError(f"{path}:{k + 1}: READY TIME {parts[4]} > DUE DATE {parts[5]}")
        if vals[3] < 0 or vals[6] < 0:
            raise ProblemError(f"{path}:{k + 1}: negative DEMAND or SERVICE TIME")
        rows.append(vals)
    if len(rows) < 2:
        raise ProblemError(f"{path}: needs the depot row and at least one customer row")
    if customers is not None:
        if customers < 1:
            raise ProblemError(f"customers: must be >= 1, got {customers}")
        if customers > len(rows) - 1:
            raise ProblemError(
                f"customers: file {path} has only {len(rows) - 1}, asked for {customers}"
            )
        rows = rows[: customers + 1]
    a = np.array(rows)
    return SolomonInstance(
        name=path.stem,
        vehicles=int(vehicles),
        capacity=capacity,
        ids=a[:, 0].astype(int),
        xy=a[:, 1:3].copy(),
        demand=a[:, 3].copy(),
        ready=a[:, 4].copy(),
        due=a[:, 5].copy(),
        service=a[:, 6].copy(),
    )


def _isnum(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def distances(inst: SolomonInstance, convention: Convention = "truncated") -> np.ndarray:
    d = np.sqrt(((inst.xy[:, None, :] - inst.xy[None, :, :]) ** 2).sum(axis=2))
    if convention == "truncated":
        # floor(10 d) / 10 with a guard so 12.3 stored as 12.29999 stays 12.3
        return np.floor(d * 10.0 + 1e-9) / 10.0
    if convention == "exact":
        return d
    raise ProblemError(f"distance: expected 'exact' or 'truncated', got {convention!r}")


def to_seq(inst: SolomonInstance, convention: Convention = "truncated") -> SeqInstance:
    d = distances(inst, convention)
    m = inst.vehicles
    return SeqInstance(
        travel=d,
        cost=d,
        earliest=inst.ready,
        latest=inst.due,
        service=inst.service,
        starts=np.zeros(m, dtype=int),
        ready=np.full(m, inst.ready[0]),
        ends=np.zeros(m, dtype=int),
        tasks=np.arange(1, inst.n),
        demand=inst.demand,
        capacity=inst.capacity,
    )


def solve_solomon_file(
    path: str | Path,
    customers: int | None = None,
    distance: Convention = "truncated",
    time_limit: float = 30.0,
    seed: int = 0,
    params: AcoConfig | None = None,
) -> dict[str, Any]:
    """Read and solve; returns {"vehicles", "distance", "routes", "feasible", "seconds"}.

    ``routes`` hold customer numbers as in the file (depot left out); ``feasible``
    means every customer is served within its window and capacity.
    """
    t0 = time.perf_counter()
    inst = read_solomon(path, customers)
    seq = to_seq(inst, distance)
    params = params or AcoConfig(max_iterations=1_000_000)
    stop = FirstOf(MaxRuntime(time_limit), MaxIterations(params.max_iterations))
    res = solve(seq, stop, seed, params)
    ev = evaluate(seq, res.best.routes)
    routes = [[int(inst.ids[j]) for j in r] for r in res.best.routes if r]
    dist = float(ev.arc_cost)
    return {
        "vehicles": len(routes),
        "distance": round(dist, 1) if distance == "truncated" else dist,
        "routes": routes,
        "feasible": bool(ev.feasible and not res.best.unserved),
        "seconds": time.perf_counter() - t0,
    }


__all__ += ["Convention"]
