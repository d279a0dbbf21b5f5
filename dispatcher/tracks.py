"""What the dispatcher knows of each robot: its reports, the plans sent, and where it goes.

`RobotTrack` is the core's record of one robot. The helpers read a track the way
traffic handling needs it: whether a task is still ahead (`busy`), the next
waypoints of its plan (`ahead`), a point some metres on along it (`goal_ahead`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from schemas.config import RobotConfig
from schemas.robot import Plan, PlanTask, Pose2D, RobotState

AHEAD_WAYPOINTS = 60  # of another robot's plan kept clear when backing off (~30 m)
JOINT_GOAL_M = 4.0  # a joint plan takes each jammed robot this far on along its plan


@dataclass
class RobotTrack:
    """One robot: its config, its latest report, the plans sent to it, its liveness."""

    config: RobotConfig
    start: Pose2D
    alive: bool | None = None  # None: never heard of
    state: RobotState | None = None
    plan: Plan | None = None  # the last plan sent
    sent: dict[int, Plan] = field(default_factory=dict)
    refused: set[int] = field(default_factory=set)
    hold_ends: dict[int, list[tuple[int, PlanTask]]] = field(default_factory=dict)
    triggered: bool = False
    trigger_at: float = -math.inf
    lag: float = 0.0
    # Token gone but its tasks kept: until `suspect_until` (None: until the dispatcher's
    # own link is back) the robot may return and say what it finished.
    suspect: bool = False
    suspect_until: float | None = None
    incarnation: str | None = None  # of the agent process, from its states
    applied: int = 0  # its completions applied, up to this seq (for the plan's done_ack)

    @property
    def robot_id(self) -> str:
        return self.config.robot_id

    @property
    def pose(self) -> Pose2D:
        return self.state.pose if self.state is not None else self.start

    def driving(self) -> tuple[Plan | None, int]:
        """The plan the robot follows (or is about to) and the highest waypoint reached on it.

        A plan sent but not yet in the robot's reports (and not refused) counts as
        adopted at its start: agents take a new plan within milliseconds.
        """
        st = self.state
        latest = self.plan
        if latest is not None and latest.revision not in self.refused and (
                st is None or st.revision != latest.revision):
            return latest, 0
        if st is None or st.revision is None:
            return None, -1
        p = self.sent.get(st.revision)
        if p is None or p.plan_id != st.plan_id:
            return None, -1
        return p, st.waypoint_index

    def holds(self, key: tuple[str, str]) -> bool:
        """The plan the robot reports driving may still serve task `key`.

        A robot with no report, or on a plan this dispatcher does not know, might."""
        st = self.state
        if st is None:
            return self.plan is not None and has(self.plan, key)
        if st.revision is None:
            return False
        p = self.sent.get(st.revision)
        return p is None or p.plan_id != st.plan_id or has(p, key)


def busy(track: RobotTrack) -> bool:
    """The robot's plan still has a task ahead of it."""
    plan, reached = track.driving()
    return plan is not None and any(t.waypoint_index >= reached for t in plan.tasks)


def goal_ahead(track: RobotTrack) -> tuple[float, float]:
    """Where a jammed robot's joint plan takes it: `JOINT_GOAL_M` on along its plan (the
    plan's end if nearer; where it stands without one)."""
    here = (track.pose.x, track.pose.y)
    pts = ahead(track)
    if not pts:
        return here
    # From the plan's point nearest the robot: a report may lag behind where it stands.
    k = min(range(len(pts)), key=lambda i: math.hypot(pts[i][0] - here[0],
                                                      pts[i][1] - here[1]))
    run = 0.0
    for p in pts[k:]:
        run += math.hypot(p[0] - here[0], p[1] - here[1])
        here = p
        if run >= JOINT_GOAL_M:
            break
    return here


def goal_past(track: RobotTrack, point: tuple[float, float], past_m: float,
              near_m: float) -> tuple[float, float] | None:
    """Where a joint plan ahead of a conflict at `point` takes the robot: `past_m` on
    along its plan from the plan's point nearest `point`. None when its plan does not
    come within `near_m` of it (it is not part of that conflict any more)."""
    pts = ahead(track)
    if not pts:
        return None
    k = min(range(len(pts)), key=lambda i: math.hypot(pts[i][0] - point[0],
                                                      pts[i][1] - point[1]))
    if math.hypot(pts[k][0] - point[0], pts[k][1] - point[1]) > near_m:
        return None
    here, run = pts[k], 0.0
    for p in pts[k + 1:]:
        run += math.hypot(p[0] - here[0], p[1] - here[1])
        here = p
        if run >= past_m:
            break
    return here


def ahead(track: RobotTrack, n: int = AHEAD_WAYPOINTS) -> list[tuple[float, float]]:
    """Where the robot drives next: its plan's next `n` waypoints."""
    plan, reached = track.driving()
    if plan is None:
        return []
    return [(w.x, w.y) for w in plan.waypoints[max(reached, 0):max(reached, 0) + n]]


def has(plan: Plan, key: tuple[str, str]) -> bool:
    """`plan` carries task `key` (order id, task id)."""
    return any((t.order_id, t.task_id) == key for t in plan.tasks)


__all__ = ["AHEAD_WAYPOINTS", "JOINT_GOAL_M", "RobotTrack", "ahead", "busy", "goal_ahead",
           "goal_past", "has"]
