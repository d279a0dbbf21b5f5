"""`planner.plan()` is reachable as the issue names it, without importing numba for geometry."""

from __future__ import annotations

import subprocess
import sys

import planner
from planner.api import plan


def test_plan_is_exported() -> None:
    """planner.plan and the problem types are the public entry points."""
    assert planner.plan is plan
    assert {"PlanningProblem", "RobotStart", "TaskRequest", "MaxRuntime"} <= set(planner.__all__)


def test_geometry_import_stays_light() -> None:
    """Agents import planner geometry without loading the compiled sequencing core."""
    code = "import sys, planner.footprint, planner.motion; print('numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
