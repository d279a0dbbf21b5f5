"""Multi-agent path finding on a time-expanded graph: PBS and prioritised planning.

`pbs(problem, stop)` is the entry point; `prioritised` is the fixed-order baseline.
Conflicts (vertex, footprint, edge swap) count only within the problem's window,
as in rolling-horizon planning (RHCR).
"""

from __future__ import annotations

from planner.mapf.movingai import GridGraph, ScenRow, grid_graph, read_grid, read_scen, scen_problem
from planner.mapf.pbs import Budget, Conflict, MapfResult, Stop, first_conflict, pbs, prioritised
from planner.mapf.problem import MapfAgent, MapfError, MapfProblem, from_networkx
from planner.mapf.space_time import (
    DistanceCache,
    Reservations,
    SearchResult,
    plan_path,
    reserve,
)

__all__ = [
    "Budget", "Conflict", "DistanceCache", "GridGraph", "MapfAgent", "MapfError", "MapfProblem",
    "MapfResult", "Reservations", "ScenRow", "SearchResult", "Stop", "first_conflict",
    "from_networkx", "grid_graph", "pbs", "plan_path", "prioritised", "read_grid", "read_scen",
    "reserve", "scen_problem",
]
