"""Which plan the robot follows: adoption, stale revisions, refusals (pure).

A plan replaces the current one when its `plan_id` differs or its `revision`
is higher; a lower or equal revision of the current plan is stale and ignored
silently (the advanced subscriber may deliver a cached sample twice). A plan
is accepted only if its first waypoint is within `tolerance` metres of the
robot's pose; the robot then drives from where it is to that waypoint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

from schemas.errors import SchemaError
from schemas.robot import Plan

MAX_REASON = 1000  # RobotEvent.reason holds at most 1024 characters


class Verdict(StrEnum):
    ACCEPT = "accept"
    REJECT = "reject"
    STALE = "stale"


@dataclass(frozen=True)
class Decision:
    verdict: Verdict
    plan: Plan | None = None
    reason: str = ""


def shorten(text: str) -> str:
    return text if len(text) <= MAX_REASON else text[: MAX_REASON - 3] + "..."


class PlanFollower:
    """Remembers the plan in force and the last (plan_id, revision) seen, decides on new ones."""

    def __init__(self, robot_id: str, tolerance: float) -> None:
        self.robot_id = robot_id
        self.tolerance = tolerance
        self.current: Plan | None = None
        self._seen: tuple[str, int] | None = None

    def decide_bytes(self, payload: bytes, x: float, y: float) -> Decision:
        """Decode a plan-key payload and decide; a malformed one is refused, never raised."""
        try:
            plan = Plan.from_bytes(payload)
        except SchemaError as exc:
            return Decision(Verdict.REJECT, reason=shorten(f"malformed plan: {exc}"))
        return self.decide(plan, x, y)

    def decide(self, plan: Plan, x: float, y: float) -> Decision:
        if plan.robot_id != self.robot_id:
            return Decision(Verdict.REJECT, plan,
                            f"plan {plan.plan_id!r} is for robot {plan.robot_id!r}, "
                            f"not {self.robot_id!r}")
        cur = self.current
        if cur is not None and plan.plan_id == cur.plan_id and plan.revision <= cur.revision:
            return Decision(Verdict.STALE, plan)
        if self._seen == (plan.plan_id, plan.revision):
            return Decision(Verdict.STALE, plan)  # already refused once
        self._seen = (plan.plan_id, plan.revision)
        if plan.waypoints:
            w0 = plan.waypoints[0]
            dist = math.hypot(w0.x - x, w0.y - y)
            if dist > self.tolerance:
                return Decision(
                    Verdict.REJECT, plan,
                    f"plan {plan.plan_id!r} rev {plan.revision}: first waypoint "
                    f"({w0.x:.2f}, {w0.y:.2f}) is {dist:.2f} m from the robot at "
                    f"({x:.2f}, {y:.2f}); tolerance {self.tolerance:g} m")
        self.current = plan
        return Decision(Verdict.ACCEPT, plan)


__all__ = ["Decision", "PlanFollower", "Verdict", "shorten"]
