"""`state` -> our `RobotState`, and task actions' FINISHED/FAILED -> task signals (6.10, 6.11).

`RobotState` (the bus contract) has no field for the battery, the errors or the VDA
node reached; `read_state` returns them beside it, unchanged, for the bridge to log
or show. Mode, from the first rule that holds:

| VDA state | mode |
|---|---|
| a FATAL error, eStop MANUAL or REMOTE, operatingMode MANUAL/SERVICE/TEACHIN | fault |
| a task action INITIALIZING or RUNNING | serving |
| `driving` | moving |
| eStop AUTOACK or a protective field violation | blocked |
| `paused`, or nodes left to traverse | waiting |
| otherwise | idle |
"""

from __future__ import annotations

import math
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from enum import StrEnum

from pydantic import ValidationError

from schemas.common import MAX_TEXT, format_errors
from schemas.robot import DoneTask, EventKind, Pose2D, RobotEvent, RobotMode, RobotState
from vda5050.errors import PositionUnknown, VdaDecodeError
from vda5050.messages.state import (
    ActionState,
    ActionStatus,
    BatteryState,
    Error,
    ErrorLevel,
    EStop,
    OperatingMode,
    State,
)
from vda5050.order_map import OrderTrack, task_of_action

_IN_CONTROL = {OperatingMode.AUTOMATIC, OperatingMode.SEMIAUTOMATIC}
_FINAL = {ActionStatus.FINISHED, ActionStatus.FAILED}
_SERVING = {ActionStatus.INITIALIZING, ActionStatus.RUNNING}


@dataclass(frozen=True)
class StateReading:
    """A VDA state as antfleet sees it: the bus `RobotState` and what it cannot carry."""

    state: RobotState
    battery: BatteryState
    errors: tuple[Error, ...]
    last_node_id: str
    last_node_sequence_id: int
    vda_order_id: str
    paused: bool
    new_base_request: bool
    """The AGV nears its decision point and asks for more base (6.10.3)."""


def _mode(msg: State) -> RobotMode:
    safety = msg.safetyState
    if (any(e.errorLevel is ErrorLevel.FATAL for e in msg.errors)
            or safety.eStop in (EStop.MANUAL, EStop.REMOTE)
            or msg.operatingMode not in _IN_CONTROL):
        return RobotMode.FAULT
    if any(a.actionStatus in _SERVING and task_of_action(a.actionId) for a in msg.actionStates):
        return RobotMode.SERVING
    if msg.driving:
        return RobotMode.MOVING
    if safety.eStop is EStop.AUTOACK or safety.fieldViolation:
        return RobotMode.BLOCKED
    if msg.paused or msg.nodeStates:
        return RobotMode.WAITING
    return RobotMode.IDLE


def _current_task(actions: Sequence[ActionState]) -> str | None:
    for a in actions:
        task = task_of_action(a.actionId)
        if task is not None and a.actionStatus not in _FINAL:
            return task[1]
    return None


def read_state(msg: State, robot_id: str, stamp: float, track: OrderTrack | None = None, *,
               incarnation: str | None = None, done: Sequence[DoneTask] = (),
               done_seq: int = 0) -> StateReading:
    """Map one AGV state; `track` is the order the bridge sent it, if any.

    The plan and waypoint come from `track` when the state is about its order: the
    waypoint is the first of the stop named by `lastNodeSequenceId` while the robot
    stands there, its last once it drives on. `stamp` is the fleet time the bridge
    received the state at; completions (`done`, `done_seq`, `incarnation`) are the
    bridge's own count, as an agent keeps it.
    """
    pos = msg.agvPosition
    if pos is None or not pos.positionInitialized:
        raise PositionUnknown(f"AGV {msg.manufacturer}/{msg.serialNumber}: state "
                              f"{msg.headerId} has no initialised agvPosition")
    plan_id: str | None = None
    revision: int | None = None
    waypoint = 0
    if track is not None and msg.orderId == track.order_id:
        plan_id, revision = track.plan_id, track.revision
        stop = track.stop_at(msg.lastNodeSequenceId, msg.lastNodeId)
        if stop is not None:
            waypoint = stop.last if msg.driving else stop.first
    v = msg.velocity
    speed = math.hypot(v.vx or 0.0, v.vy or 0.0) if v is not None else 0.0
    try:
        state = RobotState(
            robot_id=robot_id, stamp=stamp,
            pose=Pose2D(x=pos.x, y=pos.y,
                        theta=math.atan2(math.sin(pos.theta), math.cos(pos.theta))),
            speed=speed, plan_id=plan_id, revision=revision, waypoint_index=waypoint,
            mode=_mode(msg), task_id=_current_task(msg.actionStates), incarnation=incarnation,
            done_seq=done_seq, done=list(done), paused=bool(msg.paused))
    except ValidationError as exc:  # e.g. a speed that overflows: the AGV's numbers are untrusted
        raise VdaDecodeError("State", format_errors(exc)) from None
    return StateReading(state, msg.batteryState, tuple(msg.errors), msg.lastNodeId,
                        msg.lastNodeSequenceId, msg.orderId, bool(msg.paused),
                        bool(msg.newBaseRequest))


class TaskOutcome(StrEnum):
    DONE = "done"
    FAILED = "failed"


@dataclass(frozen=True)
class TaskSignal:
    """A task action that ended: FINISHED is done, FAILED a failure.

    After a cancelOrder the AGV reports the order's pending actions FAILED (6.6.3):
    the caller tells those from real failures by `vda_order_id`."""

    order_id: str
    task_id: str
    outcome: TaskOutcome
    action_id: str
    action_type: str | None
    vda_order_id: str
    description: str | None

    @property
    def key(self) -> tuple[str, str]:
        """(VDA orderId, actionId): what `task_signals(seen=...)` skips."""
        return self.vda_order_id, self.action_id


def task_signals(msg: State, seen: Collection[tuple[str, str]] = ()) -> list[TaskSignal]:
    """The task actions of `msg` that ended, except those in `seen` (`TaskSignal.key`s).

    A state repeats its action states until the next order; `seen` keeps a signal
    from being given twice. The key holds the VDA orderId, since a task cancelled
    (FAILED) in one order may be sent again, and finished, in the next."""
    out = []
    for a in msg.actionStates:
        if a.actionStatus not in _FINAL or (msg.orderId, a.actionId) in seen:
            continue
        task = task_of_action(a.actionId)
        if task is None:
            continue  # an instant action (cancelOrder, startPause, ...)
        outcome = TaskOutcome.DONE if a.actionStatus is ActionStatus.FINISHED else (
            TaskOutcome.FAILED)
        out.append(TaskSignal(task[0], task[1], outcome, a.actionId, a.actionType, msg.orderId,
                              a.resultDescription))
    return out


def signal_event(signal: TaskSignal, robot_id: str, stamp: float, plan_id: str | None = None,
                 revision: int | None = None) -> RobotEvent:
    """The bus event for a signal: `task_done`, or a `fault` naming the failed task.

    The bus has no task failure event (this stage does not change the contract): a
    fault with the task's ids and the AGV's reason is the nearest."""
    if signal.outcome is TaskOutcome.DONE:
        return RobotEvent(robot_id=robot_id, stamp=stamp, kind=EventKind.TASK_DONE,
                          task_id=signal.task_id, order_id=signal.order_id, plan_id=plan_id,
                          revision=revision)
    reason = (f"VDA 5050 action {signal.action_id} ({signal.action_type or 'task'}) FAILED"
              + (f": {signal.description}" if signal.description else ""))
    return RobotEvent(robot_id=robot_id, stamp=stamp, kind=EventKind.FAULT,
                      task_id=signal.task_id, order_id=signal.order_id, plan_id=plan_id,
                      revision=revision, reason=reason[:MAX_TEXT])


__all__ = ["StateReading", "TaskOutcome", "TaskSignal", "read_state", "signal_event",
           "task_signals"]
