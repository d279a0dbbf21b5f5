"""The planning problem: a roadmap, robots with their start poses, tasks with time windows.

Times are absolute fleet seconds. A `PlanningProblem` validates itself when built, so
everything downstream (leg tables, the sequencing instance, path expansion) may trust
it; a bad field raises `ProblemError` naming it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import networkx as nx
import numpy as np

from planner.errors import ProblemError
from planner.legcache import LegCache
from schemas.config import Footprint, Kinematics, ObjectiveWeights


@runtime_checkable
class RoadmapLike(Protocol):
    """What the planner needs of `planner.roadmap.Roadmap`.

    `graph` has int nodes with a `pos` attribute and edges with a `length`
    attribute; `positions[i]` is node i's (x, y); `stations` maps a name to a node.
    """

    @property
    def graph(self) -> nx.Graph: ...

    @property
    def positions(self) -> np.ndarray: ...

    @property
    def stations(self) -> Mapping[str, int]: ...

    def nearest_node(self, x: float, y: float) -> int: ...

    @property
    def leg_cache(self) -> LegCache:
        """Where planner.legs keeps its searches on this roadmap (one per roadmap)."""
        ...


@dataclass(frozen=True)
class RobotStart:
    """A robot's pose when the plan starts, the fleet time it is free, its limits."""

    robot_id: str
    x: float
    y: float
    theta: float
    ready_at: float = 0.0
    kinematics: Kinematics = field(default_factory=Kinematics)
    footprint: Footprint = field(default_factory=Footprint)


@dataclass(frozen=True)
class TaskRequest:
    """Visit `station` and arrive within [earliest, latest]; then stay `service_time` s."""

    task_id: str
    order_id: str
    station: str
    earliest: float
    latest: float
    service_time: float = 0.0


def _finite(value: Any, where: str) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ProblemError(f"{where}: must be a finite number (got {value!r})")


@dataclass(frozen=True)
class PlanningProblem:
    """Robots and tasks on one roadmap, with the weights of eq. (8) and the f3 threshold."""

    roadmap: RoadmapLike
    robots: tuple[RobotStart, ...]
    tasks: tuple[TaskRequest, ...]
    weights: ObjectiveWeights = field(default_factory=ObjectiveWeights)
    turn_threshold: float = math.pi / 8
    max_tasks_per_robot: int | None = None
    """At most this many of the problem's tasks on one robot's route (None: no bound)."""

    def __post_init__(self) -> None:
        # Accept lists from callers but store tuples so the problem stays immutable.
        object.__setattr__(self, "robots", tuple(self.robots))
        object.__setattr__(self, "tasks", tuple(self.tasks))
        if not self.robots:
            raise ProblemError("robots: at least one robot is required")
        cap = self.max_tasks_per_robot
        if cap is not None and (isinstance(cap, bool) or not isinstance(cap, int) or cap < 1):
            raise ProblemError(f"max_tasks_per_robot: must be an integer >= 1 (got {cap!r})")
        _finite(self.turn_threshold, "turn_threshold")
        if not 0.0 <= self.turn_threshold <= math.pi:
            raise ProblemError(
                f"turn_threshold: must lie in [0, pi] rad (got {self.turn_threshold!r})")
        seen: set[str] = set()
        for i, r in enumerate(self.robots):
            where = f"robots[{i}]"
            if not isinstance(r, RobotStart):
                raise ProblemError(f"{where}: expected RobotStart (got {type(r).__name__})")
            if not r.robot_id:
                raise ProblemError(f"{where}.robot_id: must not be empty")
            if r.robot_id in seen:
                raise ProblemError(f"{where}.robot_id {r.robot_id!r}: repeated")
            seen.add(r.robot_id)
            for name in ("x", "y", "theta", "ready_at"):
                _finite(getattr(r, name), f"{where}.{name}")
        stations = self.roadmap.stations
        seen = set()
        for i, t in enumerate(self.tasks):
            where = f"tasks[{i}]"
            if not isinstance(t, TaskRequest):
                raise ProblemError(f"{where}: expected TaskRequest (got {type(t).__name__})")
            if not t.task_id:
                raise ProblemError(f"{where}.task_id: must not be empty")
            if t.task_id in seen:
                raise ProblemError(f"{where}.task_id {t.task_id!r}: repeated")
            seen.add(t.task_id)
            if t.station not in stations:
                raise ProblemError(
                    f"{where}.station {t.station!r}: not a station of the roadmap")
            for name in ("earliest", "latest", "service_time"):
                _finite(getattr(t, name), f"{where}.{name}")
            if t.earliest > t.latest:
                raise ProblemError(
                    f"{where}: earliest {t.earliest:g} > latest {t.latest:g}")
            if t.service_time < 0:
                raise ProblemError(
                    f"{where}.service_time: must be >= 0 (got {t.service_time:g})")

    def robot(self, robot_id: str) -> RobotStart:
        for r in self.robots:
            if r.robot_id == robot_id:
                return r
        raise ProblemError(f"robot {robot_id!r}: not in the problem")

    def task(self, task_id: str) -> TaskRequest:
        for t in self.tasks:
            if t.task_id == task_id:
                return t
        raise ProblemError(f"task {task_id!r}: not in the problem")

    @property
    def start_time(self) -> float:
        """The earliest fleet time any robot is free (the makespan reference)."""
        return min(r.ready_at for r in self.robots)


__all__ = ["PlanningProblem", "RoadmapLike", "RobotStart", "TaskRequest"]
