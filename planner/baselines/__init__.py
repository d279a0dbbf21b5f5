"""Baselines the paper compares ACO with (sec. III): A*, Hybrid A*, RRT*, GA, PSO.

Path planners (`astar`, `hybrid_astar`, `rrt_star`) plan point-to-point paths on the
occupancy grid and visit several tasks in earliest-deadline-first order
(`sequencing.edf_routes`). The order optimisers (`ga`, `pso`) search the task order
on the same `SeqInstance`, and so the same objective F, as the ACO, with a budget
counted in evaluated solutions. Failures are typed (`NoPathError`), never None.
"""

from planner.baselines.astar import astar_grid
from planner.baselines.dubins import DubinsPath, dubins_paths, dubins_shortest
from planner.baselines.ga import GaParams, HistoryPoint, OrderResult, solve_ga
from planner.baselines.gridutil import GridFrame, grid_frame
from planner.baselines.hybrid_astar import FootprintChecker, HybridAStarParams, hybrid_astar
from planner.baselines.pso import PsoParams, solve_pso
from planner.baselines.result import BaselineError, NoPathError, PathResult, StartBlockedError
from planner.baselines.rrt_star import RrtStarParams, rrt_star, shortcut
from planner.baselines.sequencing import Evaluator, decode, edf_permutation, edf_routes

__all__ = [
    "BaselineError", "DubinsPath", "Evaluator", "FootprintChecker", "GaParams", "GridFrame",
    "HistoryPoint", "HybridAStarParams", "NoPathError", "OrderResult", "PathResult", "PsoParams",
    "RrtStarParams", "StartBlockedError", "astar_grid", "decode", "dubins_paths",
    "dubins_shortest", "edf_permutation", "edf_routes", "grid_frame", "hybrid_astar", "rrt_star",
    "shortcut", "solve_ga", "solve_pso",
]
