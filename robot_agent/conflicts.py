"""Conflict prediction between robots (python-fcl via planner/footprint.py) and the yield rule.

Yield rule (deterministic, cannot deadlock two robots into overlap):
- a predicted overlap only concerns a robot whose own motion takes part in it
  (a robot standing still over the horizon never yields: the mover must);
- if the other robot is predicted to stay still (no plan, idle, blocked,
  faulty, or holding for the whole horizon), this robot's motion causes the
  overlap, so it stops;
- if both move, the lower `(priority, robot_id)` stops and the higher keeps
  going. Head-on, the lower stops first, then the higher sees a stopped robot
  in its way and stops too; both then ask the dispatcher for a replan.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from planner.footprint import PoseT, overlap, swept
from planner.motion import HEADING_EPS, SAME_PLACE
from schemas.config import Footprint

Rank = tuple[int, str]


def rank(priority: int, robot_id: str) -> Rank:
    """Right of way: higher wins; ties broken by robot id so the order is total."""
    return (priority, robot_id)


def first_overlap(fp_a: Footprint, mine: Sequence[PoseT], fp_b: Footprint,
                  theirs: Sequence[PoseT], margin: float) -> int | None:
    """Index of the first time sample where the two predicted footprints overlap."""
    for k, (a, b) in enumerate(zip(mine, theirs, strict=True)):
        if overlap(fp_a, a, fp_b, b, margin):
            return k
    return None


def is_static(poses: Sequence[PoseT], eps: float = SAME_PLACE,
              eps_rad: float = HEADING_EPS) -> bool:
    """True when a predicted pose sequence never leaves its first pose."""
    x0, y0, t0 = poses[0]
    return all(abs(x - x0) <= eps and abs(y - y0) <= eps and abs(t - t0) <= eps_rad
               for x, y, t in poses)


def must_yield(me: Rank, other: Rank, other_static: bool) -> bool:
    """Whether this robot stops for a predicted overlap with `other` (see module doc)."""
    return other_static or me < other


@dataclass(frozen=True)
class Conflict:
    """A predicted overlap with `other` at fleet time `t` around (x, y)."""

    other: str
    t: float
    x: float
    y: float
    yield_: bool


__all__ = [
    "Conflict", "PoseT", "Rank", "first_overlap", "is_static", "must_yield", "overlap", "rank",
    "swept",
]
