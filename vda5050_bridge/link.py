"""One robot's side of the bridge, pure: plans in, VDA messages out; VDA state in, bus out.

`RobotLink` holds what the bridge knows of one AGV: the order it sent (`OrderTrack`),
the plan it maps, the last node the AGV reported, and the AGV's completions, which the
bridge numbers itself (an incarnation per bridge start, `done_seq` from 1) and repeats
in every `RobotState` until a plan's `done_ack` covers them, as our agents do. The
shell (`service.py`) passes the fleet time and the wall clock in and does all I/O.

Plan handling (6.6): the first plan is a new order released to
`granted_base_end(plan, now, lookahead)`; a newer revision is stitched when
`base_change` finds none, else it replaces the order (cancelOrder, then the new one;
no cancel when the AGV already finished the order). `tick` stitches the same plan
further as its holds pass. A plan that brings back a task the AGV already finished
gets the task dropped from the order and `task_done` again (`already done`).
An AGV back ONLINE without any order of ours, or refusing ours, gets it again.
"""

from __future__ import annotations

import secrets
from collections import deque
from dataclasses import dataclass, field
from datetime import datetime

from schemas.common import MAX_TEXT
from schemas.errors import SchemaError
from schemas.robot import MAX_DONE_LISTED, DoneTask, EventKind, Plan, RobotEvent, RobotState
from vda5050.connection_map import link_of
from vda5050.errors import PlanNotMappable, PositionUnknown, VdaDecodeError
from vda5050.instant_map import cancel_order
from vda5050.messages.common import Decodable
from vda5050.messages.connection import Connection
from vda5050.messages.state import ActionStatus, State
from vda5050.order_map import (
    OrderSettings,
    OrderTrack,
    base_change,
    granted_base_end,
    new_order,
    replace_order,
    stitch,
    stop_of,
    task_of_action,
)
from vda5050.parse import parse
from vda5050.state_map import TaskOutcome, read_state, signal_event, task_signals
from vda5050.topics import HeaderStamper, Topic

SEEN_KEEP = 4096  # task action ends remembered, so a repeated state signals nothing twice
_FINAL = {ActionStatus.FINISHED, ActionStatus.FAILED}


@dataclass(frozen=True)
class Outgoing:
    """One MQTT message for this AGV."""

    topic: Topic
    message: Decodable


@dataclass
class Reading:
    """What one `state` message gives the bus."""

    state: RobotState | None = None
    events: list[RobotEvent] = field(default_factory=list)
    log: list[str] = field(default_factory=list)
    send: list[Outgoing] = field(default_factory=list)
    """Messages for the AGV: the current plan again when it came back without our order."""


@dataclass
class Completions:
    """The AGV's finished tasks as this bridge incarnation numbered them."""

    incarnation: str = field(default_factory=lambda: secrets.token_hex(4))
    seq: int = 0
    listed: deque[DoneTask] = field(default_factory=lambda: deque(maxlen=MAX_DONE_LISTED))
    finished: dict[tuple[str, str], None] = field(default_factory=dict)

    def add(self, order_id: str, task_id: str, arrived_at: float, done_at: float) -> None:
        self.seq += 1
        self.listed.append(DoneTask(order_id=order_id, task_id=task_id, seq=self.seq,
                                    arrived_at=max(arrived_at, 0.0),
                                    done_at=max(done_at, 0.0)))
        self.finished[(order_id, task_id)] = None
        while len(self.finished) > SEEN_KEEP:
            self.finished.pop(next(iter(self.finished)))


class RobotLink:
    """The bridge's view of one AGV (`robot_id` <-> `manufacturer`/`serial_number`)."""

    def __init__(self, robot_id: str, manufacturer: str, serial_number: str,
                 settings: OrderSettings, lookahead_s: float,
                 incarnation: str | None = None) -> None:
        self.robot_id = robot_id
        self.manufacturer = manufacturer
        self.serial_number = serial_number
        self.settings = settings
        self.lookahead_s = lookahead_s
        self.stamper = HeaderStamper(manufacturer, serial_number)
        self.completions = Completions(incarnation or secrets.token_hex(4))
        self.plan: Plan | None = None
        self.epoch = 0  # the highest plan epoch seen
        self.track: OrderTrack | None = None
        self.last_seq: int | None = None
        self.order_finished = False
        self.alive = False
        self.resync = False  # back ONLINE: check its first state holds our order
        self._resent: deque[str] = deque(maxlen=64)  # orderIds sent again after a refusal
        self._sent: deque[str] = deque(maxlen=64)  # orderIds sent to this AGV
        self.cancelled: deque[str] = deque(maxlen=64)  # orderIds we cancelled
        self._seen: dict[tuple[str, str], None] = {}
        self._started: dict[tuple[str, str], float] = {}  # task action -> first RUNNING

    # -- plans -> order / instantActions ------------------------------------------------

    def on_plan(self, payload: bytes, now: float, wall: datetime
                ) -> tuple[list[Outgoing], list[RobotEvent], list[str]]:
        """A sample of the robot's plan key: messages for the AGV, events, log lines."""
        try:
            plan = Plan.from_bytes(payload)
        except SchemaError as exc:
            return [], [], [f"bad plan ignored: {str(exc)[:300]}"]
        if plan.robot_id != self.robot_id:
            return [], [], [f"plan for {plan.robot_id!r} on {self.robot_id!r}'s key ignored"]
        if plan.epoch < self.epoch:  # from a deposed dispatcher (robot_agent.follower)
            return [], [], [f"dropped plan {plan.plan_id} rev {plan.revision} of epoch "
                            f"{plan.epoch}: epoch {self.epoch} seen, its dispatcher was deposed"]
        self.epoch = plan.epoch
        cur = self.plan
        if cur is not None and plan.plan_id == cur.plan_id and plan.revision <= cur.revision:
            return [], [], []
        ack = plan.done_ack
        if ack is not None and ack.incarnation == self.completions.incarnation:
            while self.completions.listed and self.completions.listed[0].seq <= ack.seq:
                self.completions.listed.popleft()
        events: list[RobotEvent] = []
        again = [t for t in plan.tasks if (t.order_id, t.task_id) in self.completions.finished]
        if again:
            plan = plan.model_copy(update={"tasks": [t for t in plan.tasks if t not in again]})
            events = [RobotEvent(robot_id=self.robot_id, stamp=max(now, 0.0),
                                 kind=EventKind.TASK_DONE, task_id=t.task_id,
                                 order_id=t.order_id, plan_id=plan.plan_id,
                                 revision=plan.revision, reason="already done")
                      for t in again]
        self.plan = plan
        if not plan.waypoints:
            return [], events, [f"plan {plan.plan_id} rev {plan.revision} has no waypoints"]
        try:
            return self._send(plan, now, wall), events, []
        except PlanNotMappable as exc:
            return [], events, [f"plan {plan.plan_id} rev {plan.revision} not sent: {exc}"]

    def _send(self, plan: Plan, now: float, wall: datetime) -> list[Outgoing]:
        end = granted_base_end(plan, now, self.lookahead_s)
        track = self.track
        if track is not None and base_change(track, plan, end, self.last_seq) is None:
            order, self.track = stitch(track, plan, end, self.stamper.stamp(Topic.ORDER, wall),
                                       self.settings, last_node_sequence_id=self.last_seq)
            self.order_finished = False  # it has nodes again; only a state says otherwise
            return [Outgoing(Topic.ORDER, order)]
        if track is None or self.order_finished:
            order, self.track = new_order(plan, end, self.stamper.stamp(Topic.ORDER, wall),
                                          self.settings)
            self._new_order()
            return [Outgoing(Topic.ORDER, order)]
        cancel, order, self.track = replace_order(
            track, plan, end, self.stamper.stamp(Topic.ORDER, wall),
            self.stamper.stamp(Topic.INSTANT_ACTIONS, wall), self.settings)
        self.cancelled.append(track.order_id)
        self._new_order()
        return [Outgoing(Topic.INSTANT_ACTIONS, cancel), Outgoing(Topic.ORDER, order)]

    def _new_order(self) -> None:
        self.last_seq = None
        self.order_finished = False
        if self.track is not None:
            self._sent.append(self.track.order_id)

    def tick(self, now: float, wall: datetime) -> list[Outgoing]:
        """Release more of the plan followed as its holds pass (an update, same orderId)."""
        plan, track = self.plan, self.track
        if plan is None or track is None or (plan.plan_id, plan.revision) != (
                track.plan_id, track.revision) or self.order_finished:
            return []
        end = granted_base_end(plan, now, self.lookahead_s)
        if stop_of(track.stops, end) <= track.decision:
            return []
        try:
            order, self.track = stitch(track, plan, end, self.stamper.stamp(Topic.ORDER, wall),
                                       self.settings, last_node_sequence_id=self.last_seq)
        except PlanNotMappable:
            return []
        return [Outgoing(Topic.ORDER, order)]

    # -- state / connection -> bus ------------------------------------------------------

    def _resend(self, msg: State, now: float, wall: datetime) -> list[Outgoing]:
        """The plan followed as a new order, for an AGV that came back without it (an order
        sent while it was away is lost: MQTT keeps no non-retained message for it)."""
        plan = self.plan
        if plan is None or not plan.waypoints:
            return []
        busy = bool(msg.nodeStates) or any(
            a.actionStatus not in _FINAL for a in msg.actionStates
            if task_of_action(a.actionId) is not None)
        out: list[Outgoing] = []
        if busy:
            out.append(Outgoing(Topic.INSTANT_ACTIONS,
                                cancel_order(self.stamper.stamp(Topic.INSTANT_ACTIONS, wall))))
            self.cancelled.append(msg.orderId)
        try:
            order, self.track = new_order(plan, granted_base_end(plan, now, self.lookahead_s),
                                          self.stamper.stamp(Topic.ORDER, wall), self.settings)
        except PlanNotMappable:
            return out
        self._new_order()
        return [*out, Outgoing(Topic.ORDER, order)]

    def on_state(self, payload: bytes, now: float, wall: datetime | None = None) -> Reading:
        """A `state` from this AGV's topic; never raises on what the AGV sent."""
        out = Reading()
        try:
            msg = parse(State, payload)
        except VdaDecodeError as exc:
            out.log.append(f"bad state ignored: {str(exc)[:300]}")
            return out
        if (msg.manufacturer, msg.serialNumber) != (self.manufacturer, self.serial_number):
            out.log.append(f"state naming {msg.manufacturer}/{msg.serialNumber} on "
                           f"{self.manufacturer}/{self.serial_number}'s topic ignored")
            return out
        track = self.track
        ours = track is not None and msg.orderId == track.order_id
        if self.resync:
            self.resync = False
            # An older order of ours: the newer one may still be in flight (a lost one is
            # refused by the AGV when updated, below). One we never sent: it lost ours.
            if (track is not None and not ours and wall is not None
                    and msg.orderId not in self._sent):
                out.send = self._resend(msg, now, wall)
                out.log.append(f"back without order {track.order_id} (has "
                               f"{msg.orderId or 'none'}): sent again")
                track = None  # this state is about another order
        refused = track is not None and not ours and track.order_id not in self._resent and any(
            e.errorType in ("orderError", "orderUpdateError") and any(
                r.referenceKey == "orderId" and r.referenceValue == track.order_id
                for r in e.errorReferences or ()) for e in msg.errors)
        if refused and wall is not None and track is not None:
            # The AGV refused our order (busy with another: our view of it was stale):
            # cancel what it has and send ours again, once.
            self._resent.append(track.order_id)
            out.log.append(f"order {track.order_id} refused by the AGV (has "
                           f"{msg.orderId or 'none'}): cancelled that, sent again")
            out.send = self._resend(msg, now, wall)
            track = None
        if ours:
            self.last_seq = msg.lastNodeSequenceId
            self.order_finished = not msg.nodeStates and all(
                a.actionStatus in _FINAL for a in msg.actionStates
                if task_of_action(a.actionId) is not None)
        for a in msg.actionStates:
            task = task_of_action(a.actionId)
            if task is not None and a.actionStatus is ActionStatus.RUNNING:
                self._started.setdefault(task, now)
        plan = self.plan
        for sig in task_signals(msg, self._seen):
            self._seen[sig.key] = None
            key = (sig.order_id, sig.task_id)
            started = self._started.pop(key, now)
            if sig.outcome is TaskOutcome.DONE:
                if key in self.completions.finished:
                    continue
                self.completions.add(sig.order_id, sig.task_id, started, now)
            elif sig.vda_order_id in self.cancelled:
                continue  # the pending actions of an order we cancelled (6.6.3)
            out.events.append(signal_event(sig, self.robot_id, max(now, 0.0),
                                           plan.plan_id if plan else None,
                                           plan.revision if plan else None))
        while len(self._seen) > SEEN_KEEP:
            self._seen.pop(next(iter(self._seen)))
        try:
            reading = read_state(msg, self.robot_id, max(now, 0.0),
                                 track if ours and track is not None else None,
                                 incarnation=self.completions.incarnation,
                                 done=list(self.completions.listed),
                                 done_seq=self.completions.seq)
        except PositionUnknown as exc:
            out.log.append(str(exc)[:MAX_TEXT])
            return out
        except VdaDecodeError as exc:
            out.log.append(f"state not mappable: {str(exc)[:300]}")
            return out
        out.state = reading.state
        return out

    def on_connection(self, payload: bytes) -> tuple[bool | None, str]:
        """The AGV's `connection`: (alive now, or None if unchanged or unreadable; a log line)."""
        try:
            msg = parse(Connection, payload)
        except VdaDecodeError as exc:
            return None, f"bad connection ignored: {str(exc)[:300]}"
        if (msg.manufacturer, msg.serialNumber) != (self.manufacturer, self.serial_number):
            return None, (f"connection naming {msg.manufacturer}/{msg.serialNumber} on "
                          f"{self.manufacturer}/{self.serial_number}'s topic ignored")
        change = link_of(msg)
        line = f"connection {msg.connectionState.value}"
        if change.alive == self.alive:
            return None, line
        self.alive = change.alive
        self.resync = change.alive
        return change.alive, line


__all__ = ["Completions", "Outgoing", "Reading", "RobotLink"]
