"""The sequencing problem solved by the ACO: vehicles, tasks, hard time windows.

A route of vehicle v runs ``starts[v] -> t1 -> ... -> tk -> ends[v]`` (the end is
left out when ``ends[v] == -1``: an open route, the robot just stops).  Clock:
the vehicle leaves its start at ``max(ready[v], earliest[s]) + service[s]``;
arriving at node j at time a needs ``a <= latest[j]``, service starts at
``max(a, earliest[j])`` (waiting is free) and lasts ``service[j]``.  A closed
route must reach its end node by ``latest[end]``.  Objective, lexicographic:
most tasks served, then least ``sum(cost over arcs) + makespan_weight *
max(vehicle completion time)``.  Completion is the arrival at the end node, or
the end of the last service on an open route (``ready`` for an unused one).
An empty closed route contributes ``cost[start, end]`` (0 when they coincide).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.errors import ProblemError

__all__ = ["SeqInstance", "SeqSolution"]


def _arr(value: object, name: str, shape: tuple[int, ...], dtype: type) -> np.ndarray:
    out: np.ndarray = np.ascontiguousarray(np.asarray(value, dtype=dtype))
    if out.shape != shape:
        raise ProblemError(f"{name}: expected shape {shape}, got {out.shape}")
    if dtype is float and not np.all(np.isfinite(out) | (out == np.inf)):
        raise ProblemError(f"{name}: contains NaN or -inf")
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class SeqInstance:
    """Multi-vehicle sequencing with hard time windows. Nodes 0..n-1."""

    travel: np.ndarray  # (n, n) travel time i->j (service at i NOT included)
    cost: np.ndarray  # (n, n) additive arc cost of the objective
    earliest: np.ndarray  # (n,) window open
    latest: np.ndarray  # (n,) window close (arrival must be <= latest)
    service: np.ndarray  # (n,) service time at node
    starts: np.ndarray  # (m,) start node of each vehicle
    ready: np.ndarray  # (m,) time each vehicle is at its start
    ends: np.ndarray  # (m,) end node of each vehicle, -1 = open route
    tasks: np.ndarray  # node indices that are tasks (each visited at most once)
    demand: np.ndarray | None = None  # (n,) load picked up at each node
    capacity: float | None = None  # per vehicle, with demand
    makespan_weight: float = 0.0  # objective += weight * max completion time
    turn_penalty: np.ndarray | None = None  # (n, n) extra term of eq. (6)'s heuristic

    def __post_init__(self) -> None:
        travel = np.asarray(self.travel)
        if travel.ndim != 2 or travel.shape[0] != travel.shape[1] or travel.shape[0] == 0:
            raise ProblemError(f"travel: expected a non-empty square matrix, got {travel.shape}")
        n = travel.shape[0]
        put = object.__setattr__
        put(self, "travel", _arr(self.travel, "travel", (n, n), float))
        put(self, "cost", _arr(self.cost, "cost", (n, n), float))
        put(self, "earliest", _arr(self.earliest, "earliest", (n,), float))
        put(self, "latest", _arr(self.latest, "latest", (n,), float))
        put(self, "service", _arr(self.service, "service", (n,), float))
        starts = np.asarray(self.starts)
        m = starts.shape[0] if starts.ndim == 1 else -1
        if m <= 0:
            raise ProblemError(f"starts: expected a non-empty 1-d array, got shape {starts.shape}")
        put(self, "starts", _arr(self.starts, "starts", (m,), np.int64))
        put(self, "ready", _arr(self.ready, "ready", (m,), float))
        put(self, "ends", _arr(self.ends, "ends", (m,), np.int64))
        tasks = np.asarray(self.tasks, dtype=np.int64).reshape(-1)
        put(self, "tasks", _arr(tasks, "tasks", tasks.shape, np.int64))
        if np.any(self.travel < 0) or np.any(self.service < 0):
            raise ProblemError("travel/service: negative values")
        bad = np.nonzero(self.earliest > self.latest)[0]
        if bad.size:
            i = int(bad[0])
            raise ProblemError(
                f"node {i}: window earliest {self.earliest[i]} > latest {self.latest[i]}"
            )
        for name, idx, allow_open in (
            ("starts", self.starts, False),
            ("ends", self.ends, True),
            ("tasks", self.tasks, False),
        ):
            lo = -1 if allow_open else 0
            out = np.nonzero((idx < lo) | (idx >= n))[0]
            if out.size:
                raise ProblemError(
                    f"{name}[{int(out[0])}] = {int(idx[out[0]])} not a node 0..{n - 1}"
                )
        if len(np.unique(self.tasks)) != len(self.tasks):
            raise ProblemError("tasks: duplicate node index")
        depots = set(self.starts.tolist()) | {e for e in self.ends.tolist() if e >= 0}
        clash = depots & set(self.tasks.tolist())
        if clash:
            raise ProblemError(f"tasks: node {min(clash)} is also a vehicle start/end")
        if self.demand is not None:
            put(self, "demand", _arr(self.demand, "demand", (n,), float))
            if self.capacity is None:
                raise ProblemError("capacity: required when demand is given")
        if self.capacity is not None and not (self.capacity >= 0):
            raise ProblemError(f"capacity: must be >= 0, got {self.capacity}")
        if not (np.isfinite(self.makespan_weight) and self.makespan_weight >= 0):
            raise ProblemError(
                f"makespan_weight: must be finite and >= 0, got {self.makespan_weight}"
            )
        if self.turn_penalty is not None:
            put(self, "turn_penalty", _arr(self.turn_penalty, "turn_penalty", (n, n), float))
            if np.any(self.turn_penalty < 0):
                raise ProblemError("turn_penalty: must be >= 0")

    @property
    def n_nodes(self) -> int:
        return int(self.travel.shape[0])

    @property
    def n_vehicles(self) -> int:
        return int(self.starts.shape[0])

    @property
    def n_tasks(self) -> int:
        return int(self.tasks.shape[0])


@dataclass(frozen=True)
class SeqSolution:
    """Routes (task nodes per vehicle, start/end left out) and their evaluation."""

    routes: tuple[tuple[int, ...], ...]
    served: int
    cost: float  # arc costs + makespan term
    feasible: bool
    unserved: tuple[int, ...]

    def key(self) -> tuple[int, float]:
        """Sort key: smaller is better (most served, then least cost)."""
        return (-self.served if self.feasible else 1, self.cost)
