"""Which plan the robot follows: adoption, stale revisions, refusals (pure).

A plan replaces the current one when its `plan_id` differs or its `revision`
is higher; a lower or equal revision of the current plan is stale and ignored
silently (the advanced subscriber may deliver a cached sample twice). A plan
is accepted only if its first waypoint is within `tolerance` metres of the
robot's pose; the robot then drives from where it is to that waypoint. A
refused plan delivered again is refused again, with the same reason: the first
refusal may have been lost, and the agent's state names it too (`rejected`).

A plan whose `epoch` is lower than the highest seen on any plan key comes from a
dispatcher that has lost the leadership (a paused leader waking up, its cache
re-served): it is dropped (`OLD_EPOCH`), whatever its id. A higher epoch is learnt even
from a plan otherwise stale: a new leader republishes the current plans under its epoch.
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
    OLD_EPOCH = "old_epoch"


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
        self.rejected: tuple[str, int] | None = None  # the last plan refused
        self._why = ""
        self.epoch = 0  # the highest plan epoch seen
        self.old_epoch = 0  # plans dropped for their epoch
        self.dropped = ""  # why the last one was

    def saw_epoch(self, epoch: int) -> None:
        """A plan of `epoch` exists (this robot's or a peer's): lower ones are deposed."""
        self.epoch = max(self.epoch, epoch)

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
        if plan.epoch < self.epoch:
            self.old_epoch += 1
            self.dropped = (f"dropped plan {plan.plan_id!r} rev {plan.revision} of epoch "
                            f"{plan.epoch}: epoch {self.epoch} seen, its dispatcher was deposed")
            return Decision(Verdict.OLD_EPOCH, plan, self.dropped)
        self.saw_epoch(plan.epoch)
        cur = self.current
        if cur is not None and plan.plan_id == cur.plan_id and plan.revision <= cur.revision:
            return Decision(Verdict.STALE, plan)
        ref = (plan.plan_id, plan.revision)
        if self.rejected == ref:
            return Decision(Verdict.REJECT, plan, self._why)  # refused before: say so again
        if self._seen == ref:
            return Decision(Verdict.STALE, plan)
        self._seen = ref
        if plan.waypoints:
            w0 = plan.waypoints[0]
            dist = math.hypot(w0.x - x, w0.y - y)
            if dist > self.tolerance:
                self.rejected, self._why = ref, (
                    f"plan {plan.plan_id!r} rev {plan.revision}: first waypoint "
                    f"({w0.x:.2f}, {w0.y:.2f}) is {dist:.2f} m from the robot at "
                    f"({x:.2f}, {y:.2f}); tolerance {self.tolerance:g} m")
                return Decision(Verdict.REJECT, plan, self._why)
        self.current = plan
        return Decision(Verdict.ACCEPT, plan)


__all__ = ["Decision", "PlanFollower", "Verdict", "shorten"]
