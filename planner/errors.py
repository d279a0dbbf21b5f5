"""Exception tree of the planner package."""

from __future__ import annotations


class PlannerError(Exception):
    """Base of every planner error."""


class MapError(PlannerError):
    """A map file or map spec cannot be loaded or generated."""


class RoadmapError(PlannerError):
    """The roadmap cannot serve the request (e.g. a station with no reachable node)."""


class ProblemError(PlannerError):
    """A planning problem is malformed (names the offending field)."""
