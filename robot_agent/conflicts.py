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

import math
from collections.abc import Sequence
from dataclasses import dataclass

from planner.footprint import footprint_object, objects_collide
from planner.motion import HEADING_EPS, SAME_PLACE, wrap_angle
from schemas.config import Footprint

PoseT = tuple[float, float, float]
Rank = tuple[int, str]


def rank(priority: int, robot_id: str) -> Rank:
    """Right of way: higher wins; ties broken by robot id so the order is total."""
    return (priority, robot_id)


def overlap(fp_a: Footprint, a: PoseT, fp_b: Footprint, b: PoseT, margin: float) -> bool:
    """Whether footprint `fp_a` at `a`, grown by `margin`, overlaps `fp_b` at `b`."""
    reach = fp_a.bounding_radius + fp_b.bounding_radius + margin
    if math.hypot(a[0] - b[0], a[1] - b[1]) > reach:
        return False  # cheap bounding-circle test first; fcl only for near pairs
    return objects_collide(footprint_object(fp_a, *a, inflate=margin),
                           footprint_object(fp_b, *b))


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


def swept(a: PoseT, b: PoseT, step: float = 0.05) -> list[PoseT]:
    """Poses from `a` to `b` (excluded `a`, included `b`) at most `step` m / 0.1 rad apart."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    dth = wrap_angle(b[2] - a[2])  # the way the agent turns (kinematics.advance)
    n = max(1, math.ceil(max(math.hypot(dx, dy) / step, abs(dth) / 0.1)))
    return [(a[0] + dx * k / n, a[1] + dy * k / n, a[2] + dth * k / n) for k in range(1, n + 1)]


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
