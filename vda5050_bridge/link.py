"""One robot's side of the bridge, pure: plans in, VDA messages out; VDA state in, bus out.

`RobotLink` holds what the bridge knows of one AGV: the order it sent (`OrderTrack`),
the plan it maps, the last node the AGV reported, and the AGV's completions, which the
bridge numbers itself (an incarnation per bridge start, `done_seq` from 1) and repeats
in every `RobotState` until a plan's `done_ack` covers them, as our agents do. The
shell (`service.py`) passes the fleet time and the wall clock in and does all I/O.

Plan handling (6.6): the first plan is a new order released to
`granted_base_end(plan, now, lookahead)`; a newer revision is stitched when
`base_change` finds none and it keeps every task action the AGV has not ended, else
it replaces the order (cancelOrder, then the new one; no cancel when the AGV already
finished the order). So a cancelled task always reaches the AGV as `cancelOrder`,
wherever its node is (`order_map.removed_work` says why the spec asks for it).
`tick` stitches the same plan further as its holds pass. A plan that brings back a
task the AGV already finished gets the task dropped from the order and `task_done`
again (`already done`). An AGV back ONLINE without any order of ours, or refusing
ours, gets it again.

Admission: the robot is live (its liveliness token declared) only while its AGV is
ONLINE and its last `factsheet` fits the robot's config (`check_factsheet`); an
AGV ONLINE without one is sent `factsheetRequest`. Until then plans are held, not
sent, and its states give the bus nothing; a factsheet that stops fitting drops the
token and cancels the order the AGV holds.
"""

from __future__ import annotations

import secrets
from collections import deque
from dataclasses import dataclass, field
from datetime import UTC, datetime

from schemas.common import MAX_TEXT
from schemas.config import RobotConfig
from schemas.errors import SchemaError
from schemas.robot import MAX_DONE_LISTED, DoneTask, EventKind, Plan, RobotEvent, RobotState
from vda5050.connection_map import link_of
from vda5050.errors import PlanNotMappable, PositionUnknown, VdaDecodeError, VdaError
from vda5050.factsheet_check import check_factsheet
from vda5050.instant_map import cancel_order, factsheet_request, start_pause, stop_pause
from vda5050.messages.common import Decodable
from vda5050.messages.connection import Connection
from vda5050.messages.factsheet import Factsheet
from vda5050.messages.state import ActionStatus, State
from vda5050.order_map import (
    OrderSettings,
    OrderTrack,
    base_change,
    granted_base_end,
    new_order,
    removed_work,
    stitch,
    stop_of,
    task_of_action,
)
from vda5050.parse import parse
from vda5050.state_map import TaskOutcome, read_state, signal_event, task_signals
from vda5050.topics import HeaderStamper, Topic

SEEN_KEEP = 4096  # task action ends remembered, so a repeated state signals nothing twice
CANCEL_RETRY_S = 2.0  # wall s: a cancelOrder not in the AGV's actionStates by then is lost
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
    """The bridge's view of one AGV: `robot` of the config, on its `vda_identity()`."""

    def __init__(self, robot: RobotConfig, settings: OrderSettings, lookahead_s: float,
                 incarnation: str | None = None) -> None:
        self.robot = robot
        self.robot_id = robot.robot_id
        self.manufacturer, self.serial_number = robot.vda_identity()
        self.settings = settings
        self.lookahead_s = lookahead_s
        self.stamper = HeaderStamper(self.manufacturer, self.serial_number)
        self.completions = Completions(incarnation or secrets.token_hex(4))
        self.plan: Plan | None = None
        self.epoch = 0  # the highest plan epoch seen
        self.track: OrderTrack | None = None
        self.last_seq: int | None = None
        self.order_finished = False
        self.alive = False  # its last `connection` said ONLINE
        self.fit: bool | None = None  # its last factsheet fits the config; None: none yet
        self.resync = False  # back ONLINE (or admitted): check its first state holds our order
        self._resent: deque[str] = deque(maxlen=64)  # orderIds sent again after a refusal
        self._sent: deque[str] = deque(maxlen=64)  # orderIds sent to this AGV
        self.cancelled: deque[str] = deque(maxlen=64)  # orderIds we cancelled
        self.awaiting_cancel: str | None = None  # our cancelOrder's actionId, not yet ended
        self._cancel_sent = datetime.fromtimestamp(0, UTC)  # wall time it went out
        self._seen: dict[tuple[str, str], None] = {}
        self._started: dict[tuple[str, str], float] = {}  # task action -> first RUNNING

    @property
    def live(self) -> bool:
        """ONLINE with a factsheet that fits: the robot's liveliness token is due."""
        return self.alive and self.fit is True

    # -- operator pause -> instantActions -------------------------------------------------

    def pause(self, paused: bool, wall: datetime) -> tuple[list[Outgoing], str | None]:
        """An operator's pause (`startPause`) or resume (`stopPause`) for this AGV, or why
        it cannot be sent (the AGV is not admitted: nothing reaches it then). Sent every
        time it is asked: both are idempotent, and the AGV's `paused` is the truth."""
        if not self.live:
            return [], (f"robot {self.robot_id!r}: its AGV {self.manufacturer}/"
                        f"{self.serial_number} is not online with a fitting factsheet")
        make = start_pause if paused else stop_pause
        return [Outgoing(Topic.INSTANT_ACTIONS,
                         make(self.stamper.stamp(Topic.INSTANT_ACTIONS, wall)))], None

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
        self._ack(plan)
        plan, events = self._drop_done(plan, now)
        self.plan = plan
        if self.fit is not True:
            return [], events, [f"plan {plan.plan_id} rev {plan.revision} held: the AGV has "
                                "no factsheet that fits the fleet"]
        if self.awaiting_cancel is not None:
            return [], events, []  # sent as a new order once the cancel ended
        log: list[str] = []
        try:
            return self._send(plan, now, wall, log), events, log
        except VdaError as exc:  # PlanNotMappable, or BaseChanged had stitch and base_change
            # disagreed: the plan is kept, the order left as it is
            return [], events, [*log, f"plan {plan.plan_id} rev {plan.revision} not sent: {exc}"]

    def _ack(self, plan: Plan) -> None:
        ack = plan.done_ack
        if ack is not None and ack.incarnation == self.completions.incarnation:
            while self.completions.listed and self.completions.listed[0].seq <= ack.seq:
                self.completions.listed.popleft()

    def _drop_done(self, plan: Plan, now: float) -> tuple[Plan, list[RobotEvent]]:
        """`plan` without the tasks the AGV finished, and `task_done` again for each."""
        again = [t for t in plan.tasks if (t.order_id, t.task_id) in self.completions.finished]
        if not again:
            return plan, []
        plan = plan.model_copy(update={"tasks": [t for t in plan.tasks if t not in again]})
        return plan, [RobotEvent(robot_id=self.robot_id, stamp=max(now, 0.0),
                                 kind=EventKind.TASK_DONE, task_id=t.task_id,
                                 order_id=t.order_id, plan_id=plan.plan_id,
                                 revision=plan.revision, reason="already done")
                      for t in again]

    def _send(self, plan: Plan, now: float, wall: datetime, log: list[str]) -> list[Outgoing]:
        track = self.track
        if not plan.waypoints:
            dropped = [] if track is None or self.order_finished else self._removed(track, plan)
            if track is not None and dropped:
                log.append(f"cancelOrder {track.order_id}: the new plan has no waypoints "
                           f"and drops {', '.join(dropped[:5])}")
                return self._cancel(wall)
            log.append(f"plan {plan.plan_id} rev {plan.revision} has no waypoints")
            return []
        end = granted_base_end(plan, now, self.lookahead_s)
        why = None if track is None else self._why_replace(track, plan, end)
        if track is not None and why is None:
            order, self.track = stitch(track, plan, end, self.stamper.stamp(Topic.ORDER, wall),
                                       self.settings, last_node_sequence_id=self.last_seq)
            self.order_finished = False  # it has nodes again; only a state says otherwise
            return [Outgoing(Topic.ORDER, order)]
        if track is None or self.order_finished:
            order, self.track = new_order(plan, end, self.stamper.stamp(Topic.ORDER, wall),
                                          self.settings)
            self._new_order()
            return [Outgoing(Topic.ORDER, order)]
        log.append(f"cancelOrder {track.order_id}: {why}"[:MAX_TEXT])
        return self._cancel(wall)

    def _removed(self, track: OrderTrack, plan: Plan) -> list[str]:
        ended = {aid for oid, aid in self._seen if oid == track.order_id}
        return removed_work(track, plan, ended)

    def _why_replace(self, track: OrderTrack, plan: Plan, end: int) -> str | None:
        """Why `plan` cannot be stitched onto `track`: it drops a task action the AGV has
        not ended (6.6.3, see `removed_work`), or it changes the base (6.6.2)."""
        removed = [] if self.order_finished else self._removed(track, plan)
        if removed:
            return f"the new plan drops {', '.join(removed[:5])}"
        return base_change(track, plan, end, self.last_seq)

    def _cancel(self, wall: datetime, order_id: str | None = None) -> list[Outgoing]:
        """cancelOrder for the order the AGV holds (`order_id`, default ours). The plan's
        new order waits for a state that shows the cancel ended (`_release`): an AGV
        still stopping reports cancelOrder RUNNING, and a new order then is refused
        (6.6.3; Figure 8 step 3: it is still executing an order)."""
        cancelled = order_id or (self.track.order_id if self.track is not None else None)
        if cancelled is not None:
            self.cancelled.append(cancelled)
        self.track = None
        self.order_finished = False
        return self._send_cancel(wall)

    def _send_cancel(self, wall: datetime) -> list[Outgoing]:
        msg = cancel_order(self.stamper.stamp(Topic.INSTANT_ACTIONS, wall))
        self.awaiting_cancel = msg.actions[0].actionId
        self._cancel_sent = wall
        return [Outgoing(Topic.INSTANT_ACTIONS, msg)]

    def _release(self, msg: State, now: float, wall: datetime) -> list[Outgoing]:
        """The plan's new order once the AGV's state shows our cancelOrder ended, or shows
        it idle (no nodes, every action final: it had no order). A cancel the AGV does not
        list `CANCEL_RETRY_S` after it went out, or sent before it came back ONLINE, was
        lost (MQTT keeps nothing for a client away): sent again (cancelOrder is idempotent,
        6.8.1)."""
        ended = any(a.actionId == self.awaiting_cancel and a.actionStatus in _FINAL
                    for a in msg.actionStates)
        idle = not msg.nodeStates and all(a.actionStatus in _FINAL for a in msg.actionStates)
        if ended or idle:
            self.awaiting_cancel = None
            return self._fresh(now, wall)
        listed = any(a.actionId == self.awaiting_cancel for a in msg.actionStates)
        late = (wall - self._cancel_sent).total_seconds() > CANCEL_RETRY_S
        if self.resync or (late and not listed):
            self.resync = False
            return self._send_cancel(wall)
        return []

    def _fresh(self, now: float, wall: datetime) -> list[Outgoing]:
        """A new order for the plan held, released as far as granted at `now`."""
        plan = self.plan
        if plan is None or not plan.waypoints:
            return []
        try:
            order, self.track = new_order(plan, granted_base_end(plan, now, self.lookahead_s),
                                          self.stamper.stamp(Topic.ORDER, wall), self.settings)
        except PlanNotMappable:
            return []
        self._new_order()
        return [Outgoing(Topic.ORDER, order)]

    def _new_order(self) -> None:
        self.last_seq = None
        self.order_finished = False
        if self.track is not None:
            self._sent.append(self.track.order_id)

    def tick(self, now: float, wall: datetime) -> list[Outgoing]:
        """Release more of the plan followed as its holds pass (an update, same orderId)."""
        plan, track = self.plan, self.track
        if plan is None or track is None or (plan.plan_id, plan.revision) != (
                track.plan_id, track.revision) or self.order_finished or self.fit is not True:
            return []
        end = granted_base_end(plan, now, self.lookahead_s)
        if stop_of(track.stops, end) <= track.decision:
            return []
        try:
            order, self.track = stitch(track, plan, end, self.stamper.stamp(Topic.ORDER, wall),
                                       self.settings, last_node_sequence_id=self.last_seq)
        except VdaError:  # the plan followed cannot grow (a base change waits for a plan)
            return []
        return [Outgoing(Topic.ORDER, order)]

    # -- state / connection / factsheet -> bus ------------------------------------------

    def _resend(self, msg: State, now: float, wall: datetime) -> list[Outgoing]:
        """The plan followed as a new order, for an AGV that came back without it (an order
        sent while it was away is lost: MQTT keeps no non-retained message for it); an
        AGV busy with another order gets cancelOrder first, the order once that ended."""
        plan = self.plan
        if plan is None or not plan.waypoints:
            return []
        busy = bool(msg.nodeStates) or any(
            a.actionStatus not in _FINAL for a in msg.actionStates
            if task_of_action(a.actionId) is not None)
        return self._cancel(wall, msg.orderId) if busy else self._fresh(now, wall)

    def on_state(self, payload: bytes, now: float, wall: datetime | None = None) -> Reading:
        """A `state` from this AGV's topic; never raises on what the AGV sent. Nothing for
        the bus until the AGV's factsheet fits."""
        out = Reading()
        msg = self._parse_state(payload, out.log)
        if msg is None or self.fit is not True:
            return out
        track: OrderTrack | None = None  # mid-cancel, this state is about the cancelled order
        if self.awaiting_cancel is not None:
            out.send = self._release(msg, now, wall) if wall is not None else []
        else:
            track = self._reconcile(msg, now, wall, out)
        ours = track is not None and msg.orderId == track.order_id
        if ours:
            self.last_seq = msg.lastNodeSequenceId
            self.order_finished = not msg.nodeStates and all(
                a.actionStatus in _FINAL for a in msg.actionStates
                if task_of_action(a.actionId) is not None)
        out.events = self._signals(msg, now)
        out.state = self._map(msg, now, track if ours else None, out.log)
        return out

    def _parse_state(self, payload: bytes, log: list[str]) -> State | None:
        try:
            msg = parse(State, payload)
        except VdaDecodeError as exc:
            log.append(f"bad state ignored: {str(exc)[:300]}")
            return None
        if (msg.manufacturer, msg.serialNumber) != (self.manufacturer, self.serial_number):
            log.append(f"state naming {msg.manufacturer}/{msg.serialNumber} on "
                       f"{self.manufacturer}/{self.serial_number}'s topic ignored")
            return None
        return msg

    def _reconcile(self, msg: State, now: float, wall: datetime | None,
                   out: Reading) -> OrderTrack | None:
        """The order this state is measured against, after sending ours again to an AGV
        back without it or refusing it (then None: the state is about another order)."""
        track = self.track
        ours = track is not None and msg.orderId == track.order_id
        want = (track.order_id if track is not None else
                f"for plan {self.plan.plan_id} rev {self.plan.revision}" if self.plan else "")
        if self.resync:
            self.resync = False
            # An older order of ours: the newer one may still be in flight (a lost one is
            # refused by the AGV when updated, below). One we never sent: it lost ours.
            if (self.plan is not None and not ours and wall is not None
                    and msg.orderId not in self._sent):
                out.send = self._resend(msg, now, wall)
                if out.send:
                    out.log.append(f"back without order {want} (has {msg.orderId or 'none'})"
                                   ": sent again")
                return None
        if track is not None and not ours and wall is not None and self._refused(msg, track):
            # The AGV refused our order (busy with another: our view of it was stale):
            # cancel what it has and send ours again, once.
            self._resent.append(track.order_id)
            out.log.append(f"order {track.order_id} refused by the AGV (has "
                           f"{msg.orderId or 'none'}): cancelled that, sent again")
            out.send = self._resend(msg, now, wall)
            return None
        return track

    def _refused(self, msg: State, track: OrderTrack) -> bool:
        return track.order_id not in self._resent and any(
            e.errorType in ("orderError", "orderUpdateError") and any(
                r.referenceKey == "orderId" and r.referenceValue == track.order_id
                for r in e.errorReferences or ()) for e in msg.errors)

    def _signals(self, msg: State, now: float) -> list[RobotEvent]:
        """Task events for the task actions that ended since the last state, once each."""
        for a in msg.actionStates:
            task = task_of_action(a.actionId)
            if task is not None and a.actionStatus is ActionStatus.RUNNING:
                self._started.setdefault(task, now)
        plan = self.plan
        events: list[RobotEvent] = []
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
            events.append(signal_event(sig, self.robot_id, max(now, 0.0),
                                       plan.plan_id if plan else None,
                                       plan.revision if plan else None))
        while len(self._seen) > SEEN_KEEP:
            self._seen.pop(next(iter(self._seen)))
        return events

    def _map(self, msg: State, now: float, track: OrderTrack | None,
             log: list[str]) -> RobotState | None:
        try:
            return read_state(msg, self.robot_id, max(now, 0.0), track,
                              incarnation=self.completions.incarnation,
                              done=list(self.completions.listed),
                              done_seq=self.completions.seq).state
        except PositionUnknown as exc:
            log.append(str(exc)[:MAX_TEXT])
        except VdaDecodeError as exc:
            log.append(f"state not mappable: {str(exc)[:300]}")
        return None

    def on_connection(self, payload: bytes, wall: datetime) -> tuple[list[Outgoing], str]:
        """The AGV's `connection`: messages for it (factsheetRequest when ONLINE without a
        factsheet) and a log line; `live` tells whether its token is due."""
        try:
            msg = parse(Connection, payload)
        except VdaDecodeError as exc:
            return [], f"bad connection ignored: {str(exc)[:300]}"
        if (msg.manufacturer, msg.serialNumber) != (self.manufacturer, self.serial_number):
            return [], (f"connection naming {msg.manufacturer}/{msg.serialNumber} on "
                        f"{self.manufacturer}/{self.serial_number}'s topic ignored")
        change = link_of(msg)
        line = f"connection {msg.connectionState.value}"
        if change.alive == self.alive:
            return [], line
        self.alive = self.resync = change.alive
        if change.alive and self.fit is None:
            # 6.15: the master control may ask for the factsheet (the AGV's is retained,
            # so it usually came first; one that sends none is asked once per connect).
            return [Outgoing(Topic.INSTANT_ACTIONS, factsheet_request(
                self.stamper.stamp(Topic.INSTANT_ACTIONS, wall)))], (
                f"{line}; no factsheet yet: factsheetRequest sent")
        return [], line

    def on_factsheet(self, payload: bytes, wall: datetime) -> tuple[list[Outgoing], str]:
        """The AGV's `factsheet` against the robot's config: admitted or refused (a log
        line naming every field that does not fit); a cancel if it stops fitting."""
        try:
            sheet = parse(Factsheet, payload)
        except VdaDecodeError as exc:
            return [], f"bad factsheet ignored: {str(exc)[:300]}"
        if (sheet.manufacturer, sheet.serialNumber) != (self.manufacturer, self.serial_number):
            return [], (f"factsheet naming {sheet.manufacturer}/{sheet.serialNumber} on "
                        f"{self.manufacturer}/{self.serial_number}'s topic ignored")
        problems = check_factsheet(sheet, self.robot)
        was, self.fit = self.fit, not problems
        if problems:
            line = ("refused: factsheet " + "; ".join(str(p) for p in problems))[:MAX_TEXT]
            busy = was is True and self.track is not None and not self.order_finished
            return (self._cancel(wall) if busy else []), line
        if was is not True:
            self.resync = self.alive  # a plan held meanwhile goes out with its next state
        return [], "factsheet fits the fleet"


__all__ = ["Completions", "Outgoing", "Reading", "RobotLink"]
