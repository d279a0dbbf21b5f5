"""Exception tree of the robot_agent package."""

from __future__ import annotations


class AgentError(Exception):
    """Base of every robot agent error."""


class FaultSpecError(AgentError):
    """A `--faults` spec item cannot be parsed (the message names the item)."""


class StartPoseError(AgentError):
    """The robot's start pose cannot be determined (bad --start, unknown station)."""


__all__ = ["AgentError", "FaultSpecError", "StartPoseError"]
