"""Expand task sequences into timed waypoint paths (the Plan semantics of the bus).

A robot's path runs from its start pose through the roadmap nodes of each leg to
every task station in turn, timed by `planner.motion.time_path` from the heading
it actually has (so the turn at a station is exact here, unlike in the leg table);
blended legs keep their arcs (`TimedPoint.curvature`).
At a task the path holds: the arrival waypoint at the arrival time, then a
duplicate at max(arrival, earliest) + service_time; the robot leaves from there.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner.errors import PlannerError
from planner.legs import Leg
from planner.metrics import PathMetrics, path_metrics
from planner.motion import TimedPoint, time_path
from planner.problem import RobotStart, TaskRequest

ON_TIME_EPS = 1e-6  # s, as planner.metrics.TaskOutcome.on_time


@dataclass(frozen=True)
class RouteTask:
    """One task on a route: its arrival waypoint and planned times (fleet seconds)."""

    task_id: str
    order_id: str
    waypoint_index: int  # the arrival waypoint; the hold duplicate follows it
    arrival: float
    start: float  # max(arrival, earliest)
    end: float  # start + service_time
    on_time: bool


@dataclass(frozen=True)
class RobotRoute:
    """A robot's timed path and the tasks it serves on it."""

    robot_id: str
    task_ids: tuple[str, ...]
    waypoints: tuple[TimedPoint, ...]
    tasks: tuple[RouteTask, ...]
    metrics: PathMetrics
    curved: bool = False
    """Its legs are blended (planner.blending): the waypoints carry arcs, and the metrics
    are the corners' (`planner.metrics.path_metrics` with curvature)."""

    @property
    def xy(self) -> np.ndarray:
        return np.asarray([(p.x, p.y) for p in self.waypoints], dtype=float).reshape(-1, 2)

    @property
    def curvature(self) -> np.ndarray | None:
        """Curvature of the move into each waypoint when `curved`, else None."""
        if not self.curved:
            return None
        return np.asarray([p.curvature for p in self.waypoints], dtype=float)

    @property
    def finish(self) -> float:
        """When the robot is done: the end of its last task (its start time if idle)."""
        return self.tasks[-1].end if self.tasks else self.waypoints[0].t


def expand_route(robot: RobotStart, tasks: Sequence[TaskRequest], legs: Sequence[Leg],
                 turn_threshold: float) -> RobotRoute:
    """Timed path of `robot` serving `tasks` in order; `legs[k]` ends at tasks[k]'s station.

    legs[0] starts at the robot's pose, legs[k] (k > 0) at tasks[k-1]'s station.
    """
    if len(tasks) != len(legs):
        raise PlannerError(f"expand_route: {len(tasks)} tasks but {len(legs)} legs")
    kin = robot.kinematics
    wps: list[TimedPoint] = [TimedPoint(robot.x, robot.y, robot.theta, robot.ready_at)]
    out: list[RouteTask] = []
    for task, leg in zip(tasks, legs, strict=True):
        here = wps[-1]
        timed = time_path(leg.xy, here.theta, here.t, kin, curvature=leg.curvature)
        # The leg's first point is where the robot already stands (the hold point, or
        # the start pose); the robot turns there, which time_path accounts for.
        wps.extend(timed[1:])
        last = wps[-1]
        end_xy = leg.xy[-1]
        arrival_pt = TimedPoint(float(end_xy[0]), float(end_xy[1]), last.theta, last.t,
                                curvature=last.curvature if len(timed) > 1 else 0.0)
        if len(timed) <= 1:
            wps.append(arrival_pt)  # zero-length leg: the task still gets its waypoint
        else:
            wps[-1] = arrival_pt
        index = len(wps) - 1
        arrival = arrival_pt.t
        start = max(arrival, task.earliest)
        end = start + task.service_time
        wps.append(TimedPoint(arrival_pt.x, arrival_pt.y, arrival_pt.theta, end))
        out.append(RouteTask(task.task_id, task.order_id, index, arrival, start, end,
                             arrival <= task.latest + ON_TIME_EPS))
    xy = np.asarray([(p.x, p.y) for p in wps], dtype=float)
    curved = any(leg.curvature is not None for leg in legs)
    kappa = np.asarray([p.curvature for p in wps], dtype=float) if curved else None
    return RobotRoute(robot.robot_id, tuple(t.task_id for t in tasks), tuple(wps),
                      tuple(out), path_metrics(xy, turn_threshold, curvature=kappa), curved)


__all__ = ["RobotRoute", "RouteTask", "expand_route"]
