"""The paper's scenarios: the map, the robots, the tasks and their windows (sec. III)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from planner.baselines import (
    FootprintChecker,
    GridFrame,
    grid_frame,
)
from planner.grid import OccupancyGrid
from planner.mapgen import generate_warehouse
from planner.metrics import TaskOutcome
from planner.problem import PlanningProblem, RobotStart, TaskRequest
from planner.roadmap import Roadmap, build_roadmap
from planner.seq.exact import MAX_EXACT_TASKS
from schemas.config import Footprint, Kinematics, ObjectiveWeights
from schemas.mapspec import WarehouseMapSpec

WINDOW = (5.0, 30.0)  # s, the paper's range
MIN_WIDTH = 1.0  # s
SERVICE = 0.0  # s
TURN_THRESHOLD = math.pi / 8  # f3 threshold (PlannerConfig default)
KIN = Kinematics()
FOOTPRINT = Footprint()
N_ANTS = 20
TABLE_ITERATIONS = 200  # ACO iterations per table run (GA/PSO: the same evaluations)
FIG2_ITERATIONS = 1000  # the paper's Fig. 2
EXACT_MAX = min(14, MAX_EXACT_TASKS)  # instance tasks (reachable in their window) for the DP
EXACT_MAX_FLEET = 9  # the same with several robots

METHODS = [
    "A*",
    "GA",
    "PSO",
    "RRT*",
    "RRT*+shortcut",
    "Hybrid A*",
    "EDF (roadmap)",
    "ACO",
    "optimal",
]


@dataclass(frozen=True)
class Scenario:
    index: int
    n_tasks: int
    problem: PlanningProblem
    points: tuple[tuple[float, float], ...]  # task points (the stations' roadmap nodes)


@dataclass
class MethodRun:
    """One method on one scenario: the paper's metrics on its final path."""

    method: str
    scenario: int
    n_tasks: int
    length: float
    seconds: float
    mean_turn: float
    total_turn: float
    smoothness: float
    completion: float
    makespan: float
    objective: float
    served: int
    evaluations: int = 0
    failure: str = ""
    paths: list[np.ndarray] = field(default_factory=list)  # one polyline per robot
    outcomes: tuple[TaskOutcome, ...] = ()
    curvatures: list[np.ndarray] = field(default_factory=list)
    """Per robot, the curvature of the move into each point of its path (Hybrid A*'s arcs);
    empty for polylines."""


@dataclass
class Context:
    """What every method shares: map, roadmap, grid views."""

    grid: OccupancyGrid
    roadmap: Roadmap
    frame: GridFrame
    checker: FootprintChecker


def make_context() -> Context:
    grid = generate_warehouse(WarehouseMapSpec())
    roadmap = build_roadmap(grid, FOOTPRINT)
    frame = grid_frame(grid, FOOTPRINT.bounding_radius)
    return Context(grid, roadmap, frame, FootprintChecker(grid, FOOTPRINT, 0.05))


def draw_window(rng: np.random.Generator) -> tuple[float, float]:
    while True:
        a, b = sorted(rng.uniform(WINDOW[0], WINDOW[1], 2))
        if b - a >= MIN_WIDTH:
            return float(a), float(b)


def make_scenario(
    ctx: Context,
    index: int,
    seed: int,
    tasks: tuple[int, int],
    kin: Kinematics = KIN,
    robots: int = 1,
) -> Scenario:
    rng = np.random.default_rng([seed, index])
    n = int(rng.integers(tasks[0], tasks[1] + 1))
    shelf = sorted(s for s in ctx.roadmap.stations if not s.startswith("dock"))
    picks = list(rng.permutation(shelf))
    while len(picks) < n:
        picks.append(str(rng.choice(shelf)))
    reqs = []
    for k in range(n):
        a, b = draw_window(rng)
        reqs.append(TaskRequest(f"t{k + 1:02d}", "paper", str(picks[k]), a, b, SERVICE))
    docks = sorted(
        (s for s in ctx.roadmap.stations if s.startswith("dock")), key=lambda s: int(s[4:])
    )
    if not 1 <= robots <= len(docks):
        raise ValueError(f"robots: expected 1..{len(docks)} (one per dock), got {robots}")
    starts = []
    for r in range(robots):
        dock = ctx.roadmap.positions[ctx.roadmap.stations[docks[r]]]
        starts.append(
            RobotStart(
                f"r{r + 1}", float(dock[0]), float(dock[1]), math.pi / 2, 0.0, kin, FOOTPRINT
            )
        )
    problem = PlanningProblem(
        ctx.roadmap, tuple(starts), tuple(reqs), ObjectiveWeights(), TURN_THRESHOLD
    )
    pts = tuple(
        tuple(float(v) for v in ctx.roadmap.positions[ctx.roadmap.stations[t.station]])
        for t in reqs
    )
    return Scenario(index, n, problem, pts)  # type: ignore[arg-type]
