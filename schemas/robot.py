"""Messages between the dispatcher and the robot agents: plans, states, events."""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated, Self

from pydantic import Field, StrictBool, model_validator

from schemas.common import Finite, FleetSeconds, Id, Message, NonNegative, StrictModel, Text
from schemas.orders import MAX_SERVICE_SECONDS, TimeWindow

MAX_WAYPOINTS = 5000
MAX_PLAN_TASKS = 200


class Pose2D(StrictModel):
    """A planar pose in map metres and radians."""

    x: Finite
    y: Finite
    theta: Finite = 0.0


MAX_CURVATURE = 100.0  # 1/m: Kinematics.max_curvature's bound


class Waypoint(StrictModel):
    """A pose the robot must reach no earlier than fleet time `t`.

    `reverse`: the robot drives to this point rear first (its body faces away
    from the direction of travel), as a robot backing out of a jam must.

    `curvature` (1/m, left turns positive): the move from the previous waypoint to
    this one is the arc of that curvature through both (turning less than pi), not a
    straight line; consecutive moves whose tangents meet are driven without stopping
    (blended plans, `[roadmap] smoothing = "blend"`). Left out of the JSON when 0, so
    straight plans read as they always did."""

    x: Finite
    y: Finite
    theta: Finite
    t: FleetSeconds
    reverse: bool = False
    curvature: Annotated[float, Field(ge=-MAX_CURVATURE, le=MAX_CURVATURE, allow_inf_nan=False,
                                      exclude_if=lambda v: v == 0.0)] = 0.0


class PlanTask(StrictModel):
    """A task served at `waypoint_index` of a plan; window in absolute fleet seconds."""

    task_id: Id
    order_id: Id
    waypoint_index: Annotated[int, Field(ge=0)]
    window: TimeWindow
    service_time: Annotated[float, Field(ge=0.0, le=MAX_SERVICE_SECONDS, allow_inf_nan=False)] = 0.0


MAX_REVISION = 2**53  # exact in every JSON reader; a dispatcher never gets near it
MAX_DONE_LISTED = 32  # task completions a state repeats until the dispatcher acknowledges


class DoneAck(StrictModel):
    """The dispatcher has applied the completions of agent `incarnation` up to `seq`."""

    incarnation: Id
    seq: Annotated[int, Field(ge=0, le=MAX_REVISION)]


class Plan(Message):
    """A robot's whole plan; a higher `revision` replaces a lower one.

    `plan_id` is `<robot_id>.<dispatcher incarnation>`: a plan from a restarted
    dispatcher (without its journal its revisions start again) has a new id, and an
    agent takes a plan whose id differs from its current one.

    `epoch` is the leadership term of the dispatcher that sent it: with an etcd journal,
    the revision at which it became the fleet's leader (higher for every later leader);
    0 with SQLite or none. An agent drops a plan whose epoch is lower than the highest
    it has seen: it comes from a leader that was deposed."""

    robot_id: Id
    plan_id: Id
    revision: Annotated[int, Field(ge=0, le=MAX_REVISION)]
    waypoints: Annotated[list[Waypoint], Field(max_length=MAX_WAYPOINTS)]
    tasks: Annotated[list[PlanTask], Field(max_length=MAX_PLAN_TASKS)] = []
    done_ack: DoneAck | None = None
    epoch: Annotated[int, Field(ge=0, le=MAX_REVISION)] = 0

    @model_validator(mode="after")
    def _consistent(self) -> Self:
        for i in range(1, len(self.waypoints)):
            if self.waypoints[i].t < self.waypoints[i - 1].t:
                raise ValueError(
                    f"waypoints.{i}.t ({self.waypoints[i].t:g}) is earlier than "
                    f"waypoints.{i - 1}.t ({self.waypoints[i - 1].t:g})"
                )
        for k, task in enumerate(self.tasks):
            if task.waypoint_index >= len(self.waypoints):
                raise ValueError(
                    f"tasks.{k}.waypoint_index ({task.waypoint_index}) is past the last "
                    f"waypoint ({len(self.waypoints) - 1})"
                )
        return self


class RobotMode(StrEnum):
    IDLE = "idle"
    MOVING = "moving"
    SERVING = "serving"
    WAITING = "waiting"
    BLOCKED = "blocked"
    FAULT = "fault"


class DoneTask(StrictModel):
    """A task this agent incarnation finished: `seq` counts its completions from 1."""

    order_id: Id
    task_id: Id
    seq: Annotated[int, Field(ge=1, le=MAX_REVISION)]
    arrived_at: FleetSeconds
    done_at: FleetSeconds


class RobotState(Message):
    """Published by each agent at 10 Hz fleet time.

    It carries what the robot finished (`done`, the completions after the last one
    the dispatcher acknowledged, at most MAX_DONE_LISTED), so a lost `task_done`
    event is made good by the next state, and the plan it refused last, so a lost
    `plan_rejected` is too."""

    robot_id: Id
    pose: Pose2D
    speed: NonNegative
    plan_id: Id | None = None
    revision: Annotated[int, Field(ge=0, le=MAX_REVISION)] | None = None
    # Highest plan waypoint reached: while holding at a stop it advances through the
    # duplicate (hold) waypoints whose `t` has come; the stop's last one counts on leaving.
    waypoint_index: Annotated[int, Field(ge=0, le=MAX_WAYPOINTS)] = 0
    mode: RobotMode
    task_id: Id | None = None
    incarnation: Id | None = None  # random per agent process start
    done_seq: Annotated[int, Field(ge=0, le=MAX_REVISION)] = 0
    done: Annotated[list[DoneTask], Field(max_length=MAX_DONE_LISTED)] = []
    rejected_plan_id: Id | None = None
    rejected_revision: Annotated[int, Field(ge=0, le=MAX_REVISION)] | None = None
    # An operator paused the robot (`robots/<id>/pause`): it stands where it stopped,
    # mode `waiting`, until resumed; for a VDA 5050 AGV, its state's `paused`.
    paused: bool = False


class PauseRequest(Message):
    """Query payload on `robots/<id>/pause`: `paused` true stops the robot where it is
    and holds it, false lets it go on with its plan. Idempotent."""

    paused: StrictBool  # "yes" or 1 must not pause a robot


class PauseReply(Message):
    """The robot's answer: whether it is paused now (for a VDA 5050 AGV: the instant
    action was sent; its state's `paused` confirms it)."""

    robot_id: Id
    paused: bool
    note: Text | None = None


class EventKind(StrEnum):
    PLAN_ACCEPTED = "plan_accepted"
    PLAN_REJECTED = "plan_rejected"
    TASK_ARRIVED = "task_arrived"
    TASK_STARTED = "task_started"
    TASK_DONE = "task_done"
    CONFLICT_DETECTED = "conflict_detected"
    REPLAN_REQUESTED = "replan_requested"
    FAULT = "fault"


class Conflict(StrictModel):
    """A predicted footprint overlap: who, where, when (fleet seconds)."""

    robots: Annotated[list[Id], Field(min_length=2, max_length=16)]
    x: Finite
    y: Finite
    t: FleetSeconds


class RobotEvent(Message):
    """Progress and trouble reported by an agent on `robots/<id>/events`."""

    robot_id: Id
    kind: EventKind
    task_id: Id | None = None
    order_id: Id | None = None
    plan_id: Id | None = None
    revision: Annotated[int, Field(ge=0, le=MAX_REVISION)] | None = None
    conflict: Conflict | None = None
    reason: Text | None = None


__all__ = [
    "MAX_CURVATURE", "MAX_DONE_LISTED", "MAX_REVISION", "Conflict", "DoneAck", "DoneTask",
    "EventKind", "FleetSeconds", "PauseReply", "PauseRequest", "Plan", "PlanTask", "Pose2D",
    "RobotEvent",
    "RobotMode", "RobotState", "Waypoint",
]
