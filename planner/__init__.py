"""Pure planning: maps, roadmap, costs, objectives f1-f4/F, ACO, baselines, reservations.

`planner.plan(problem, stop, seed, params)` is the entry point. The names below
load lazily (PEP 562) so processes that need only geometry (agents, the
recorder) do not import the compiled sequencing core.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "plan": "planner.api",
    "PlanResult": "planner.api",
    "earliest_arrival": "planner.api",
    "PlanningProblem": "planner.problem",
    "RobotStart": "planner.problem",
    "TaskRequest": "planner.problem",
    "MaxRuntime": "planner.seq.stop",
    "MaxIterations": "planner.seq.stop",
    "NoImprovement": "planner.seq.stop",
    "FirstOf": "planner.seq.stop",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'planner' has no attribute {name!r}")
