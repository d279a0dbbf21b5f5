"""The JSON problem file of `antfleet plan PROBLEM.json` and its loader.

    {
      "map": {"kind": "warehouse"},              # schemas.mapspec MapSpec
      "roadmap": {"lattice_m": 0.5},             # RoadmapSpec (optional)
      "robots": [{"robot_id": "r1", "start": "dock1"},           # a station, or
                 {"robot_id": "r2", "start": {"x": 3, "y": 2, "theta": 0.0},
                  "ready_at": 0.0, "kinematics": {...}, "footprint": {...}}],
      "tasks": [{"task_id": "t1", "station": "s01",
                 "window": {"earliest": 5, "latest": 30}, "service_time": 1.0}],
      "weights": {"w1": 0.4, "w2": 0.3, "w3": 0.15, "w4": 0.15},
      "turn_threshold_rad": 0.3927,
      "aco": {"n_ants": 20}                       # schemas.config AcoConfig
    }

Times are absolute fleet seconds. The roadmap is built for the largest robot
footprint (by bounding radius), so every robot fits wherever the roadmap goes.
Loading is the only place in `planner` that reads files (DESIGN.md).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Self

from pydantic import Field, ValidationError, model_validator

from planner.errors import PlannerError, ProblemError
from planner.problem import PlanningProblem, RobotStart, TaskRequest
from schemas.common import FleetSeconds, Id, StrictModel, format_errors
from schemas.config import AcoConfig, Footprint, Kinematics, ObjectiveWeights
from schemas.mapspec import MapSpec, RoadmapSpec, WarehouseMapSpec
from schemas.orders import TimeWindow
from schemas.robot import Pose2D

if TYPE_CHECKING:
    from planner.roadmap import Roadmap

MAX_ROBOTS = 1000
MAX_TASKS = 10_000


class ProblemRobot(StrictModel):
    """A robot of the problem: a start pose, or a station name (heading `theta` there)."""

    robot_id: Id
    start: Pose2D | Id
    theta: Annotated[float, Field(allow_inf_nan=False)] = 0.0  # used with a station start
    ready_at: FleetSeconds = 0.0
    kinematics: Kinematics = Kinematics()
    footprint: Footprint = Footprint()


class ProblemTask(StrictModel):
    task_id: Id
    order_id: Id = "problem"
    station: Id
    window: TimeWindow
    service_time: Annotated[float, Field(ge=0.0, le=86_400.0, allow_inf_nan=False)] = 0.0


class ProblemFile(StrictModel):
    """A planning problem as a file: map, roadmap, robots, tasks, objective, ACO params."""

    map: MapSpec = WarehouseMapSpec()
    roadmap: RoadmapSpec = RoadmapSpec()
    robots: Annotated[list[ProblemRobot], Field(min_length=1, max_length=MAX_ROBOTS)]
    tasks: Annotated[list[ProblemTask], Field(max_length=MAX_TASKS)] = []
    weights: ObjectiveWeights = ObjectiveWeights()
    turn_threshold_rad: Annotated[
        float, Field(ge=0.0, le=math.pi, allow_inf_nan=False)] = math.pi / 8
    aco: AcoConfig = AcoConfig()

    @model_validator(mode="after")
    def _unique_ids(self) -> Self:
        for what, ids in (("robots", [r.robot_id for r in self.robots]),
                          ("tasks", [t.task_id for t in self.tasks])):
            dup = sorted({i for i in ids if ids.count(i) > 1})
            if dup:
                raise ValueError(f"{what}: ids repeated: {dup}")
        return self


def _roadmap(pf: ProblemFile, base_dir: Path) -> Roadmap:
    from planner.mapgen import generate_warehouse
    from planner.roadmap import build_roadmap

    if isinstance(pf.map, WarehouseMapSpec):
        grid = generate_warehouse(pf.map)
    else:
        from planner.maps import load_map  # ROS / MovingAI loaders

        grid = load_map(pf.map, base_dir)
    footprint = max((r.footprint for r in pf.robots), key=lambda f: f.bounding_radius)
    return build_roadmap(grid, footprint, pf.roadmap)


def problem_from_model(pf: ProblemFile, base_dir: str | Path = ".") -> PlanningProblem:
    """Build the map and roadmap of `pf` and the PlanningProblem on it."""
    rm = _roadmap(pf, Path(base_dir))
    robots = []
    for i, r in enumerate(pf.robots):
        if isinstance(r.start, Pose2D):
            x, y, theta = r.start.x, r.start.y, r.start.theta
        else:
            if r.start not in rm.stations:
                raise ProblemError(
                    f"robots[{i}].start {r.start!r}: not a station of the roadmap")
            x, y = (float(v) for v in rm.positions[rm.stations[r.start]])
            theta = r.theta
        robots.append(RobotStart(r.robot_id, x, y, theta, r.ready_at, r.kinematics,
                                 r.footprint))
    tasks = [TaskRequest(t.task_id, t.order_id, t.station, t.window.earliest,
                         t.window.latest, t.service_time) for t in pf.tasks]
    return PlanningProblem(rm, tuple(robots), tuple(tasks), pf.weights,
                           pf.turn_threshold_rad)


def load_problem(path: str | Path) -> tuple[PlanningProblem, AcoConfig]:
    """Read a problem file; errors name the file and the offending field."""
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise ProblemError(f"{p}: no such file") from None
    except OSError as exc:
        raise ProblemError(f"{p}: cannot read ({exc.strerror})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ProblemError(f"{p}: invalid JSON at line {exc.lineno} column {exc.colno}: "
                           f"{exc.msg}") from None
    try:
        pf = ProblemFile.model_validate(data)
    except ValidationError as exc:
        raise ProblemError(f"{p}: " + "; ".join(format_errors(exc))) from None
    try:
        problem = problem_from_model(pf, p.parent)
    except PlannerError as exc:
        raise ProblemError(f"{p}: {exc}") from None
    return problem, pf.aco


__all__ = ["ProblemFile", "ProblemRobot", "ProblemTask", "load_problem", "problem_from_model"]
