"""Results and failures shared by the baseline planners."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from planner.errors import PlannerError


class BaselineError(PlannerError):
    """Base of the baseline planners' errors."""


class NoPathError(BaselineError):
    """A path planner found no collision-free path (the message says between what and why)."""


class StartBlockedError(NoPathError):
    """The start or goal pose is inside an (inflated) obstacle."""


@dataclass(frozen=True)
class PathResult:
    """A collision-free path from one point planner: polyline `xy` (N, 2) in metres.

    `theta` holds the heading at each point for planners that track it (Hybrid A*),
    otherwise it is empty. `expansions` counts search nodes expanded (A*, Hybrid A*)
    or samples drawn (RRT*).
    """

    xy: np.ndarray
    length: float
    expansions: int
    theta: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def end_heading(self) -> float | None:
        return float(self.theta[-1]) if len(self.theta) else None


def polyline_length(xy: np.ndarray) -> float:
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()) if len(pts) > 1 else 0.0


__all__ = ["BaselineError", "NoPathError", "PathResult", "StartBlockedError", "polyline_length"]
