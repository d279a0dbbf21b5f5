"""The dispatcher's pure decision core: events in, commands out.

No bus, no clock, no threads, no files: the shell (`dispatcher.service`)
stamps every event with the fleet time, feeds it to `DispatcherCore.handle`,
and carries out the commands it returns, in order. Journal writes come first
in a command list, so the shell commits them before any reply or publication
of the same list goes out (an accepted order is durable before its accept).

Planning is asked for with `StartPlanning` and its result comes back as the
`PlanReady` event, so the shell can run the ACO on a worker thread while the
core keeps answering intake within milliseconds.

Replanning triggers: a new order, a cancel, an agent's replan request or
conflict report, a rejected plan, a robot behind its plan by more than
`dispatcher.behind_threshold_s`, a robot lost (its unfinished tasks go back to
the pool) or appearing. Triggers set `dirty`; the next `Tick` batches them into
one planning run. A new order, a cancel or a lost robot's tasks are `urgent` as
well: planning starts at once when the planner is idle; otherwise the running run
is hurried (`HurryPlanning`: it returns its best so far) and the next one starts
on its result, so the work waits neither for the tick nor for a full run. An
urgent run is quick (`PlanningRequest.quick`: the ACO's first solutions, which
insert the new tasks into the current sequences); a full run improves on it once
the urgent work pauses (IMPROVE_AFTER_WALL_S), or at once when a robot asks.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
from collections import deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TypeVar

from dispatcher.archive import KEEP_FINAL, Archive, ArchivedOrder, MemoryArchive
from dispatcher.horizon import within_horizon
from dispatcher.intake import (
    Accepted,
    IntakeContext,
    KnownOrder,
    Rejected,
    RobotAvailability,
    TravelTable,
    content_digest,
    review,
)
from dispatcher.journal import (
    JournalOp,
    SaveEvent,
    SaveMeta,
    SaveOrder,
    SavePlan,
    SaveTask,
    Snapshot,
)
from dispatcher.orders import OrderBook, OrderRecord, TaskRecord
from dispatcher.plan_bounds import fitted
from dispatcher.quick import quick_movers
from dispatcher.scheduler import (
    OpenTask,
    PlannedTask,
    PlanningOutcome,
    PlanningRequest,
    Rebased,
    RobotView,
    TaskKey,
    rebase,
)
from dispatcher.tracks import RobotTrack, has
from dispatcher.traffic import Moves, Traffic
from planner.errors import RoadmapError
from planner.motion import SAME_PLACE
from planner.problem import RoadmapLike
from schemas.common import ID_MAX_LENGTH
from schemas.config import DEFAULT_CLIENT, FleetConfig
from schemas.errors import SchemaError
from schemas.fleet import MAX_LISTED_ORDERS, FleetClock, FleetStatus, OpenOrder, RobotSummary
from schemas.orders import (
    CancelAccepted,
    CancelRequest,
    OrderAccepted,
    OrderRejected,
    OrderState,
    OrderStatus,
    OutcomeCode,
    RejectCode,
    TaskState,
)
from schemas.robot import (
    DoneAck,
    EventKind,
    Plan,
    PlanTask,
    Pose2D,
    RobotEvent,
    RobotMode,
    RobotState,
    Waypoint,
)
from schemas.transport import FUTURE_STAMP_WALL_S

MALFORMED_ORDER_ID = "_malformed"
"""Status key chunk for submissions that carry no usable order id."""
PLANS_KEPT = 8  # sent plans remembered per robot, to read states that refer to older ones
RUNS_KEPT = 10_000  # planning run durations kept for the exit log
IMPROVE_AFTER_WALL_S = 0.5  # quiet time after a quick run before the full run that improves it
SETTLE_TICKS = 10  # after a restart, ticks to wait for robot states before planning anyway
DELIVERY_S = 0.05  # wall seconds from handling a plan result to the agent having the plan
# Wall seconds after the dispatcher's own link comes back for the robots' tokens to be seen
# again (the router re-announces them at once; agents reconnect within their retry period).
REJOIN_WALL_S = 3.0
REPUBLISH_FINAL = 2000  # final orders whose status is put again at start and on reconnect


# --- events -------------------------------------------------------------------------------

# Events are stamped by the agent: the dispatcher trusts a stamp no more than this many
# wall seconds before its own clock (delivery latency) and never after it.
EVENT_DELAY_WALL_S = 2.0


@dataclass(frozen=True)
class OrderSubmitted:
    now: float
    query: int
    payload: bytes
    client: str | None = DEFAULT_CLIENT
    """Who asks: the last chunk of the query's key (None: the key named no valid client)."""


@dataclass(frozen=True)
class CancelRequested:
    now: float
    query: int
    payload: bytes
    client: str | None = DEFAULT_CLIENT


@dataclass(frozen=True)
class StatusQueried:
    """A get on `orders/<id>/status` (`order_id` None: the key named no single order)."""

    now: float
    query: int
    order_id: str | None


@dataclass(frozen=True)
class RobotStateReceived:
    now: float
    robot_id: str
    payload: bytes


@dataclass(frozen=True)
class RobotEventReceived:
    now: float
    robot_id: str
    payload: bytes


@dataclass(frozen=True)
class RobotAppeared:
    now: float
    robot_id: str


@dataclass(frozen=True)
class RobotLost:
    """A robot's liveliness token dropped; `link_up` is False when the dispatcher itself
    had no router at that moment (then every token drops, and nobody is really gone)."""

    now: float
    robot_id: str
    link_up: bool = True


@dataclass(frozen=True)
class Tick:
    now: float
    link_up: bool = True


@dataclass(frozen=True)
class PlanReady:
    now: float
    outcome: PlanningOutcome


@dataclass(frozen=True)
class PlanFailed:
    """The planner raised: the request is dropped and retried on the next tick."""

    now: float
    error: str


Event = (OrderSubmitted | CancelRequested | StatusQueried | RobotStateReceived
         | RobotEventReceived | RobotAppeared | RobotLost | Tick | PlanReady | PlanFailed)


# --- commands -----------------------------------------------------------------------------

@dataclass(frozen=True)
class Persist:
    ops: tuple[JournalOp, ...]


@dataclass(frozen=True)
class Reply:
    query: int
    ok: bool
    payload: bytes


@dataclass(frozen=True)
class PublishStatus:
    status: OrderStatus


@dataclass(frozen=True)
class PublishPlan:
    plan: Plan


@dataclass(frozen=True)
class PublishFleetStatus:
    status: FleetStatus


@dataclass(frozen=True)
class StartPlanning:
    request: PlanningRequest


@dataclass(frozen=True)
class HurryPlanning:
    """Ask the running planning run to return its best so far (an order is waiting)."""


@dataclass(frozen=True)
class Notice:
    """A line for the dispatcher's log (a deadlock found and how it was broken)."""

    text: str


Command = (Persist | Reply | PublishStatus | PublishPlan | PublishFleetStatus | StartPlanning
           | HurryPlanning | Notice)
C = TypeVar("C")


# --- state --------------------------------------------------------------------------------

@dataclass
class _Out:
    """Commands being collected while handling one event (journal first)."""

    ops: list[JournalOp] = field(default_factory=list)
    cmds: list[Command] = field(default_factory=list)

    def done(self) -> list[Command]:
        return ([Persist(tuple(self.ops))] if self.ops else []) + self.cmds


class DispatcherCore:
    """Orders, robots and plans of one fleet; `handle` is the only entry point."""

    def __init__(self, config: FleetConfig, clock: FleetClock, roadmap: RoadmapLike,
                 starts: Mapping[str, Pose2D], snapshot: Snapshot | None = None,
                 seed: int = 0, incarnation: str = "d0", archive: Archive | None = None,
                 keep_final: int = KEEP_FINAL, parks: Mapping[str, Pose2D] | None = None,
                 epoch: int = 0) -> None:
        self.config = config
        self.keep_final = keep_final
        self.archive: Archive = archive if archive is not None else MemoryArchive()
        self.incarnation = incarnation  # this dispatcher process: in every plan_id
        self.epoch = epoch  # the leadership term (etcd journal), in every plan; 0 with SQLite
        self.clock = clock
        self.roadmap = roadmap
        self.travel = TravelTable(roadmap.graph, roadmap.stations,
                                  any_angle=config.roadmap.smoothing != "none")
        self.book = OrderBook()
        self.robots = {r.robot_id: RobotTrack(r, starts[r.robot_id]) for r in config.robots}
        self.parks = dict(parks if parks is not None else starts)  # where idle robots wait
        self.revision = -1
        self.dirty = False
        self.urgent = False  # an order or cancel waits: plan without waiting for the tick
        self.hurried = False  # HurryPlanning already sent for the running run
        self.planning = False
        self.seed = seed
        self.rounds = 0
        # Fleet seconds from planning request to result, smoothed, for full and quick runs.
        self.latency = {False: 0.0, True: 0.0}
        # Wall seconds of recent runs, request to result, for the exit log and benchmarks.
        self.run_wall: dict[bool, deque[float]] = {False: deque(maxlen=RUNS_KEPT),
                                                   True: deque(maxlen=RUNS_KEPT)}
        self.quick = False  # the run under way is a quick one: a full run follows it
        # The full run after a quick one waits until then (fleet time), unless a robot
        # asks for a plan: under a stream of orders it would mostly be hurried anyway,
        # and the next order would wait for it to stop.
        self.improve_at = -math.inf
        self._nodes: dict[str, tuple[float, float, int | None]] = {}  # see _node_at
        self.widened: set[TaskKey] = set()  # tasks a quick run left out, tried by a full one
        self.pooled = 0  # pending tasks the last run left out of its horizon
        self.pool_opens_at = math.inf  # when one left out for its window comes within it
        self.last_status: float = -math.inf
        self.ticks = 0
        self.restored = False
        self.stats: dict[str, int] = {"bad_states": 0, "bad_events": 0, "plans": 0,
                                      "plan_failures": 0, "plans_not_rebased": 0,
                                      "plans_without_contested": 0, "runs_quick": 0, "runs_full": 0}
        self.traffic = Traffic(config, roadmap, self.stats, DELIVERY_S * clock.speed)
        if snapshot is not None:
            self._restore(snapshot)

    # --- restore ---------------------------------------------------------------------------

    def _restore(self, snap: Snapshot) -> None:
        for order in snap.orders:
            self.book.add(order)
        self.revision = snap.max_revision
        for rid, plan in snap.plans.items():
            track = self.robots.get(rid)
            if track is not None:
                if plan.epoch != self.epoch:  # republished under this leader's epoch
                    plan = plan.model_copy(update={"epoch": self.epoch})
                track.plan = plan
                track.sent[plan.revision] = plan
        self.restored = bool(snap.orders) or bool(snap.plans)
        self.dirty = self.book.open_task_count > 0

    def restore(self, snap: Snapshot, epoch: int) -> None:
        """Resume from `snap` as leader of `epoch`: a hot standby's core, built without a
        snapshot ahead of time (its travel table takes 0.2-0.4 s), takes over."""
        if self.ticks or self.revision >= 0 or len(self.book):
            raise ValueError("restore() is for a core that has handled nothing yet")
        self.epoch = epoch
        self._restore(snap)

    def initial_ops(self) -> list[JournalOp]:
        """Journal writes for a fresh start (the fleet clock)."""
        return [SaveMeta("epoch", repr(self.clock.epoch)),
                SaveMeta("speed", repr(self.clock.speed))]

    def current_plans(self) -> list[Plan]:
        """Plans to publish again after a restart, so late joiners find them cached."""
        return [t.plan for t in self.robots.values() if t.plan is not None]

    # --- entry point -----------------------------------------------------------------------

    def handle(self, event: Event) -> list[Command]:
        out = _Out()
        if isinstance(event, OrderSubmitted):
            self._submit(event, out)
        elif isinstance(event, CancelRequested):
            self._cancel(event, out)
        elif isinstance(event, StatusQueried):
            self._status_query(event, out)
        elif isinstance(event, RobotStateReceived):
            self._state(event, out)
        elif isinstance(event, RobotEventReceived):
            self._event(event, out)
        elif isinstance(event, RobotAppeared):
            self._appeared(event, out)
        elif isinstance(event, RobotLost):
            self._lost(event, out)
        elif isinstance(event, Tick):
            self._tick(event, out)
        elif isinstance(event, PlanReady):
            self._plan_ready(event, out)
        else:
            self.planning = False
            self.dirty = True
            self.stats["plan_failures"] += 1
        return out.done()

    # --- intake ----------------------------------------------------------------------------

    def _known(self, order_id: str) -> KnownOrder | None:
        o = self.book.find(order_id)
        if o is not None:
            return KnownOrder(o.content_key, o.accepted_at, tuple(o.at_risk))
        a = self.archive.lookup(order_id)
        return None if a is None else KnownOrder(a.content_key, a.accepted_at)

    def _archived_status(self, order_id: str, now: float) -> OrderStatus | None:
        """The final state of an order that left memory (no task detail is kept)."""
        a = self.archive.lookup(order_id)
        if a is None:
            return None
        return OrderStatus(stamp=_stamp(now), order_id=order_id, state=a.state,
                           reason=a.reason, accepted_at=_stamp(a.accepted_at), owner=a.owner)

    def _archive_final(self, order: OrderRecord) -> None:
        """`order` is final: note it, and move the oldest final ones out of memory."""
        self.book.note_final(order)
        for old in self.book.evict(self.keep_final):
            self.archive.add(ArchivedOrder(old.order_id, content_digest(old.content_key),
                                           old.accepted_at, old.state, old.outcome_reason(),
                                           old.owner))

    def _unknown_client(self, client: str | None) -> str | None:
        """Why `client` may not submit or cancel at all, if it may not."""
        if client is None:
            return "the query's key must name one client: orders/submit/<client_id>"
        listed = self.config.clients
        if listed and all(c.client_id != client for c in listed):
            return f"client {client!r} is not one of the fleet's clients (config 'clients')"
        return None

    def _owner(self, order_id: str) -> str | None:
        """The client that submitted `order_id`, wherever the order is kept."""
        o = self.book.find(order_id)
        if o is not None:
            return o.owner
        a = self.archive.lookup(order_id)
        return None if a is None else a.owner

    def _may_cancel(self, client: str, owner: str) -> bool:
        return client == owner or any(c.client_id == client and c.operator
                                      for c in self.config.clients)

    def availability(self, now: float) -> list[RobotAvailability]:
        out = []
        for t in self.robots.values():
            if t.alive is False:
                continue
            node = self._node_at(t.robot_id, t.pose.x, t.pose.y)
            if node is None:
                continue  # a robot reported off the roadmap cannot serve anything now
            out.append(RobotAvailability(t.robot_id, node, now, t.config.kinematics))
        return out

    def _node_at(self, rid: str, x: float, y: float) -> int | None:
        """The roadmap node nearest robot `rid` at (x, y), kept while it stands there: each
        order's intake asks for every robot's (5 ms of a submit at 200 robots)."""
        hit = self._nodes.get(rid)
        if hit is not None and hit[0] == x and hit[1] == y:
            return hit[2]
        try:
            node: int | None = self.roadmap.nearest_node(x, y)
        except RoadmapError:
            node = None
        self._nodes[rid] = (x, y, node)
        return node

    def _submit(self, ev: OrderSubmitted, out: _Out) -> None:
        forbidden = self._unknown_client(ev.client)
        if forbidden is not None:
            out.cmds.append(Reply(ev.query, False, OrderRejected(
                stamp=_stamp(ev.now), code=RejectCode.FORBIDDEN, message=forbidden).to_bytes()))
            return
        assert ev.client is not None
        d = self.config.dispatcher
        ctx = IntakeContext(
            now=ev.now, travel=self.travel, robots=self.availability(ev.now), known=self._known,
            open_orders=self.book.open_order_count, max_open_orders=d.max_open_orders,
            accept_at_risk=d.accept_at_risk, open_tasks=self.book.open_task_count,
            max_open_tasks=d.max_open_tasks)
        res = review(ev.payload, ctx)
        stamp = _stamp(ev.now)
        if isinstance(res, Rejected):
            out.cmds.append(Reply(ev.query, False, OrderRejected(
                stamp=stamp, order_id=res.order_id, code=res.code,
                message=res.message[:1024]).to_bytes()))
            existing = self.book.find(res.order_id) if res.order_id else None
            if existing is not None:
                # The log keeps the refused resubmission; watchers keep the order's true state.
                st = existing.status(ev.now)
                out.cmds.append(PublishStatus(st.model_copy(update={
                    "code": res.code, "reason": res.message[:1024]})))
            else:
                out.cmds.append(PublishStatus(OrderStatus(
                    stamp=stamp, order_id=res.order_id or MALFORMED_ORDER_ID,
                    state=OrderState.REJECTED, code=res.code, reason=res.message[:1024])))
            return
        assert isinstance(res, Accepted)
        order = res.order
        if res.duplicate and self._owner(order.order_id) != ev.client:
            out.cmds.append(Reply(ev.query, False, OrderRejected(
                stamp=stamp, order_id=order.order_id, code=RejectCode.DUPLICATE_ID,
                message=f"order_id {order.order_id!r} was submitted by another client; "
                        "choose another id").to_bytes()))
            return
        if res.duplicate and order.order_id not in self.book:
            gone = self._archived_status(order.order_id, ev.now)  # archived: final long ago
            out.cmds.append(Reply(ev.query, True, OrderAccepted(
                stamp=stamp, order_id=order.order_id, accepted_at=_stamp(res.accepted_at),
                duplicate=True, state=gone.state if gone else None).to_bytes()))
            return
        if res.duplicate:
            rec = self.book.get(order.order_id)
        else:
            # Stored canonical: at most what the model holds, whatever padding the payload had.
            rec = OrderRecord(order.order_id, order.to_bytes(), order.content_key(), ev.now,
                              order.priority, owner=ev.client)
            for spec in order.tasks:
                rec.tasks[spec.task_id] = TaskRecord(
                    order.order_id, spec.task_id, spec.station, res.windows[spec.task_id],
                    spec.service_time, at_risk=spec.task_id in res.at_risk)
            self.book.add(rec)
            out.ops.append(SaveOrder(rec))
            self.dirty = self.urgent = True
        out.cmds.append(Reply(ev.query, True, OrderAccepted(
            stamp=stamp, order_id=order.order_id, accepted_at=_stamp(rec.accepted_at),
            duplicate=res.duplicate, at_risk=list(res.at_risk), state=rec.state).to_bytes()))
        out.cmds.append(PublishStatus(rec.status(ev.now)))
        self._maybe_plan(ev.now, out)

    def _cancel(self, ev: CancelRequested, out: _Out) -> None:
        stamp = _stamp(ev.now)

        def refuse(code: RejectCode, msg: str, oid: str | None) -> None:
            out.cmds.append(Reply(ev.query, False, OrderRejected(
                stamp=stamp, order_id=oid, code=code, message=msg[:1024]).to_bytes()))

        forbidden = self._unknown_client(ev.client)
        if forbidden is not None:
            refuse(RejectCode.FORBIDDEN, forbidden, None)
            return
        assert ev.client is not None
        try:
            req = CancelRequest.from_bytes(ev.payload)
        except SchemaError as exc:
            code = RejectCode.TOO_LARGE if "exceeds the limit" in str(exc) else \
                RejectCode.MALFORMED
            refuse(code, str(exc), None)
            return
        owner = self._owner(req.order_id)
        if owner is not None and not self._may_cancel(ev.client, owner):
            refuse(RejectCode.FORBIDDEN, f"order {req.order_id!r} was submitted by client "
                   f"{owner!r}: only it or an operator may cancel it", req.order_id)
            return
        order = self.book.find(req.order_id)
        if order is None:
            gone = self._archived_status(req.order_id, ev.now)
            if gone is not None and gone.state == OrderState.CANCELLED:
                out.cmds.append(Reply(ev.query, True, CancelAccepted(
                    stamp=stamp, order_id=req.order_id, state=gone.state).to_bytes()))
            elif gone is not None:
                refuse(RejectCode.ALREADY_FINAL,
                       f"order {req.order_id!r} is already {gone.state.value}", req.order_id)
            else:
                refuse(RejectCode.UNKNOWN_ORDER, f"order_id {req.order_id!r} is not known",
                       req.order_id)
            return
        if order.state == OrderState.CANCELLED:
            # A retried cancel whose first reply was lost: it took effect, so it is ok.
            out.cmds.append(Reply(ev.query, True, CancelAccepted(
                stamp=stamp, order_id=req.order_id, state=order.state).to_bytes()))
            return
        if order.state.final:
            refuse(RejectCode.ALREADY_FINAL,
                   f"order {req.order_id!r} is already {order.state.value}", req.order_id)
            return
        for t in order.tasks.values():
            if t.robot_id is not None and not t.state.final:
                self._trigger(t.robot_id, ev.now, force=True)
        self.book.cancel(req.order_id)
        out.ops.append(SaveOrder(order))
        out.cmds.append(Reply(ev.query, True, CancelAccepted(
            stamp=stamp, order_id=req.order_id, state=order.state).to_bytes()))
        out.cmds.append(PublishStatus(order.status(ev.now)))
        self._archive_final(order)
        self.dirty = self.urgent = True
        self._maybe_plan(ev.now, out)

    def _status_query(self, ev: StatusQueried, out: _Out) -> None:
        order = self.book.find(ev.order_id) if ev.order_id else None
        gone = self._archived_status(ev.order_id, ev.now) if ev.order_id and not order else None
        if gone is not None:
            out.cmds.append(Reply(ev.query, True, gone.to_bytes()))
            return
        if order is None:
            out.cmds.append(Reply(ev.query, False, OrderRejected(
                stamp=_stamp(ev.now), order_id=ev.order_id, code=RejectCode.UNKNOWN_ORDER,
                message=f"order_id {ev.order_id!r} is not known" if ev.order_id
                else "ask for one order: orders/<order_id>/status").to_bytes()))
            return
        out.cmds.append(Reply(ev.query, True, order.status(ev.now).to_bytes()))

    def statuses(self, now: float, recent: int = REPUBLISH_FINAL) -> list[OrderStatus]:
        """Every open order's status and the `recent` last final ones (to republish)."""
        orders = list(self.book.orders())
        final = [o for o in orders if o.state.final][-recent:] if recent else []
        return [o.status(now) for o in orders if not o.state.final] + \
            [o.status(now) for o in final]

    # --- robots ----------------------------------------------------------------------------

    def _trigger(self, robot_id: str, now: float, force: bool = False) -> None:
        """Ask for a new plan for `robot_id` (at most once per threshold unless forced)."""
        t = self.robots.get(robot_id)
        if t is None:
            return
        if not force and now - t.trigger_at < self.config.dispatcher.behind_threshold_s:
            return
        t.triggered, t.trigger_at = True, now
        self.dirty = True

    def _state(self, ev: RobotStateReceived, out: _Out) -> None:
        track = self.robots.get(ev.robot_id)
        try:
            st = RobotState.from_bytes(ev.payload)
        except SchemaError:
            self.stats["bad_states"] += 1
            return
        if track is None or st.robot_id != ev.robot_id:
            self.stats["bad_states"] += 1
            return
        if st.stamp > ev.now + FUTURE_STAMP_WALL_S * self.clock.speed:
            # A state from the future (a forged or broken clock) would otherwise shadow
            # every real report of the robot for good: out-of-order drop below.
            self.stats["bad_states"] += 1
            return
        if track.state is not None and st.stamp < track.state.stamp:
            return
        track.state = st
        if st.mode != RobotMode.BLOCKED:
            self.traffic.clear(ev.robot_id)
        self._reconcile(track, st, ev.now, out)
        self._refused_in_state(track, st, ev.now)
        plan, reached = track.driving()
        if plan is None:
            track.lag = 0.0
            return
        wps = plan.waypoints
        nxt = reached + 1
        track.lag = max(0.0, ev.now - wps[nxt].t) if nxt < len(wps) else 0.0
        if track.lag > self.config.dispatcher.behind_threshold_s:
            self._trigger(ev.robot_id, ev.now)
        self._infer_done(track, plan, reached, ev.now, out)

    def _reconcile(self, track: RobotTrack, st: RobotState, now: float, out: _Out) -> None:
        """Completions the robot lists are applied, once, whatever events were lost."""
        if st.incarnation is None:
            return
        if st.incarnation != track.incarnation:
            track.incarnation, track.applied = st.incarnation, 0  # a new agent process
        for d in st.done:
            if d.seq <= track.applied:
                continue
            track.applied = d.seq
            task = self.book.task(d.order_id, d.task_id)
            if task is None or task.state.final or not self._was_given(track, task):
                continue
            if task.arrived_at is None:
                task.arrived_at = min(d.arrived_at, now)
            self._finish(task, track.robot_id, min(d.done_at, now), out)

    def _was_given(self, track: RobotTrack, task: TaskRecord) -> bool:
        """A robot reports only tasks it was sent: others' or made-up ones are ignored."""
        rid = track.robot_id
        return task.robot_id == rid or task.left == rid or any(
            has(p, task.key) for p in track.sent.values())

    def _refused_in_state(self, track: RobotTrack, st: RobotState, now: float) -> None:
        """The state names the latest plan as refused: act as on a plan_rejected event."""
        plan = track.plan
        if plan is None or st.rejected_revision != plan.revision \
                or st.rejected_plan_id != plan.plan_id or plan.revision in track.refused:
            return
        track.refused.add(plan.revision)
        self._trigger(track.robot_id, now, force=True)

    def _infer_done(self, track: RobotTrack, plan: Plan, reached: int, now: float,
                    out: _Out) -> None:
        """Tasks whose hold the robot has left are done, even if their task_done was lost."""
        ends = track.hold_ends.get(plan.revision)
        if ends is None:
            ends = track.hold_ends[plan.revision] = _hold_ends(plan)
        for end, pt in ends:
            if end > reached:
                break  # sorted by end: nothing further is passed yet
            task = self.book.task(pt.order_id, pt.task_id)
            if task is None or task.state.final:
                continue
            if task.arrived_at is None:
                task.arrived_at = plan.waypoints[pt.waypoint_index].t + track.lag
            self._finish(task, track.robot_id, now, out, inferred=True)

    def _finish(self, task: TaskRecord, robot_id: str, now: float, out: _Out,
                inferred: bool = False) -> None:
        if not self.book.done(task, robot_id, now):
            return
        out.ops.append(SaveTask(task))
        out.ops.append(SaveEvent(robot_id, "task_done_inferred" if inferred else "task_done",
                                 task.order_id, task.task_id, now))
        self._order_changed(task.order_id, now, out)
        if self.pooled:
            self.dirty = True  # room in the horizon: a pooled task comes in

    def _order_changed(self, order_id: str, now: float, out: _Out) -> None:
        """Recompute and publish the order's status (the task tables already changed)."""
        order = self.book.get(order_id)
        before = order.state
        self.book.refresh(order_id)
        if order.state != before:
            out.ops.append(SaveOrder(order))
        out.cmds.append(PublishStatus(order.status(now)))
        if order.state.final and not before.final:
            self._archive_final(order)

    def _event(self, ev: RobotEventReceived, out: _Out) -> None:
        try:
            e = RobotEvent.from_bytes(ev.payload)
        except SchemaError:
            self.stats["bad_events"] += 1
            return
        track = self.robots.get(ev.robot_id)
        if track is None or e.robot_id != ev.robot_id:
            self.stats["bad_events"] += 1
            return
        kind = e.kind
        # The agent's stamp, bounded by the dispatcher's clock: never later than now, and
        # no earlier than delivery can take (a robot cannot backdate itself onto on-time).
        t = min(max(e.stamp, ev.now - EVENT_DELAY_WALL_S * self.clock.speed), ev.now)
        if kind in (EventKind.TASK_ARRIVED, EventKind.TASK_STARTED, EventKind.TASK_DONE):
            if e.order_id is None or e.task_id is None:
                self.stats["bad_events"] += 1
                return
            task = self.book.task(e.order_id, e.task_id)
            if task is None:
                return
            if not self._was_given(track, task):
                self.stats["bad_events"] += 1  # another robot's task, or a made-up one
                return
            if kind == EventKind.TASK_DONE:
                self._finish(task, e.robot_id, t, out)
                return
            if track.plan is None or not has(track.plan, task.key):
                # Under a plan already replaced by one without the task: the robot leaves
                # it on adopting the new one, so it stays to be planned (taken as arrived,
                # it was held by a robot that no longer had it, and never served).
                return
            if kind == EventKind.TASK_ARRIVED:
                changed = self.book.arrived(task, e.robot_id, t)
            else:
                changed = self.book.started(task, e.robot_id, t)
            if changed:
                out.ops.append(SaveTask(task))
                self._order_changed(task.order_id, ev.now, out)
        elif kind == EventKind.REPLAN_REQUESTED:
            self._trigger(e.robot_id, ev.now, force=True)
            if e.conflict is not None:
                for other in e.conflict.robots:
                    if other != e.robot_id and other in self.robots:
                        self.traffic.blocked(e.robot_id, other, t, e.conflict.x, e.conflict.y)
        elif kind == EventKind.CONFLICT_DETECTED:
            for rid in ([e.robot_id] + (list(e.conflict.robots) if e.conflict else [])):
                self._trigger(rid, ev.now)
        elif kind == EventKind.PLAN_REJECTED:
            # No revision: the agent could not even decode it (too large, say); that is a
            # refusal of the latest plan sent.
            rev = e.revision if e.revision is not None else (
                track.plan.revision if track.plan is not None else None)
            if rev is not None:
                track.refused.add(rev)
            if track.plan is not None and rev == track.plan.revision:
                self._trigger(e.robot_id, ev.now, force=True)

    def _appeared(self, ev: RobotAppeared, out: _Out) -> None:
        track = self.robots.get(ev.robot_id)
        if track is None or track.alive:
            return
        track.alive = True
        track.suspect, track.suspect_until = False, None  # back in time: its tasks stay
        self.dirty = True
        if track.plan is not None:
            # A restarted agent must not resume an old plan: it gets a fresh one.
            self._trigger(ev.robot_id, ev.now, force=True)

    def _lost(self, ev: RobotLost, out: _Out) -> None:
        """Token gone: the robot is suspect; its tasks wait for it for `suspect_s`.

        When the dispatcher had no router at the time (every token drops with it), the
        wait starts only once its link is back: nobody is known to be gone."""
        track = self.robots.get(ev.robot_id)
        if track is None or track.alive is False:
            return
        track.alive = False
        track.triggered = False
        self.traffic.clear(ev.robot_id)
        track.suspect = True
        track.suspect_until = ev.now + self.config.dispatcher.suspect_s if ev.link_up else None
        # No planning run now: its tasks are kept, and a run started here would still be
        # going when the bound ends, delaying the one that moves them.

    def _gone(self, track: RobotTrack, now: float, out: _Out) -> None:
        """Suspect past its bound: its open tasks go back to the pool for the others."""
        track.suspect, track.suspect_until = False, None
        for task in list(self.book.open_tasks()):
            if task.robot_id == track.robot_id and self.book.unassign(task, lost=True):
                out.ops.append(SaveTask(task))
                self._order_changed(task.order_id, now, out)
        # Leave a plan without tasks in the cache: a restarted agent must not redo them.
        pose = track.pose
        self._send(track, Plan(stamp=_stamp(now), robot_id=track.robot_id,
                               plan_id=self.plan_id(track.robot_id), revision=self.revision + 1,
                               waypoints=[_wp(pose, now)], tasks=[]), out)
        self.dirty = self.urgent = True  # its tasks wait: plan at once, as for a new order

    def plan_id(self, robot_id: str) -> str:
        """`<robot>.<dispatcher incarnation>`: a fresh dispatcher's plans differ in id."""
        return f"{robot_id[:ID_MAX_LENGTH - len(self.incarnation) - 1]}.{self.incarnation}"

    def next_due(self) -> float | None:
        """The fleet time a suspect robot's bound ends, if one is pending."""
        due = [t.suspect_until for t in self.robots.values()
               if t.suspect and t.suspect_until is not None]
        return min(due) if due else None

    def _suspects(self, now: float, link_up: bool, out: _Out) -> None:
        for t in self.robots.values():
            if not t.suspect:
                continue
            if t.suspect_until is None:
                if link_up:  # the tokens come back through the new link within the lease
                    t.suspect_until = now + self.config.dispatcher.suspect_s + \
                        REJOIN_WALL_S * self.clock.speed
            elif now >= t.suspect_until:
                self._gone(t, now, out)

    # --- traffic -------------------------------------------------------------------------

    def _apply(self, moves: Moves, now: float, out: _Out) -> None:
        """Send traffic handling's task-less drives, replan whom it names, log it."""
        for rid, path in moves.plans:
            self._send(self.robots[rid], self._plan_maker(rid, now)(
                [Waypoint(x=p.x, y=p.y, theta=p.theta, t=_stamp(p.t), reverse=p.reverse)
                 for p in path], []), out)
        for rid in moves.replan:
            self._trigger(rid, now, force=True)
        out.cmds += [Notice(n) for n in moves.notes]

    def _send(self, track: RobotTrack, plan: Plan, out: _Out) -> None:
        stamp: dict[str, object] = {"epoch": self.epoch} if self.epoch else {}
        if track.incarnation is not None:
            stamp["done_ack"] = DoneAck(incarnation=track.incarnation, seq=track.applied)
        if stamp:
            plan = plan.model_copy(update=stamp)
        self.revision = plan.revision
        track.plan = plan
        track.sent[plan.revision] = plan
        while len(track.sent) > PLANS_KEPT:
            track.sent.pop(min(track.sent))
        track.refused &= set(track.sent)
        track.hold_ends = {r: e for r, e in track.hold_ends.items() if r in track.sent}
        out.ops.append(SavePlan(plan))
        out.cmds.append(PublishPlan(plan))
        self.stats["plans"] += 1

    # --- ticks and planning ----------------------------------------------------------------

    def _tick(self, ev: Tick, out: _Out) -> None:
        self.ticks += 1
        if self.restored and self.ticks == 1:
            self._drop_unplannable(ev.now, out)
        if self.restored and self.ticks == SETTLE_TICKS + 1:
            # Robots that held tasks before the restart but never showed up since died
            # while we were down: their tasks go back to the pool like any lost robot's.
            for t in self.robots.values():
                if t.alive is None and (t.plan is not None and t.plan.tasks or any(
                        task.robot_id == t.robot_id for task in self.book.open_tasks())):
                    self._lost(RobotLost(ev.now, t.robot_id), out)
        self._suspects(ev.now, ev.link_up, out)
        self._apply(self.traffic.resolve(self.robots, ev.now), ev.now, out)
        for task in self.book.expire(ev.now):
            out.ops.append(SaveTask(task))
            self._order_changed(task.order_id, ev.now, out)
        if ev.now >= self.pool_opens_at:
            self.pool_opens_at = math.inf
            self.dirty = True  # a pooled task's window comes within the horizon
        period = self.config.dispatcher.status_period_s * self.clock.speed
        if ev.now - self.last_status >= period * 0.999:
            self.last_status = ev.now
            out.cmds.append(PublishFleetStatus(self.fleet_status(ev.now)))
        self._maybe_plan(ev.now, out)

    def _drop_unplannable(self, now: float, out: _Out) -> None:
        """Resumed tasks at a station this map lacks fail, instead of every plan failing."""
        for task in list(self.book.open_tasks()):
            if task.station in self.roadmap.stations:
                continue
            self.book.end(task, TaskState.UNSERVED, OutcomeCode.UNREACHABLE,
                          f"station {task.station!r} is not on the map this dispatcher "
                          "resumed with")
            out.ops.append(SaveTask(task))
            self._order_changed(task.order_id, now, out)

    def _maybe_plan(self, now: float, out: _Out) -> None:
        """Start a planning run if something changed and the planner is idle.

        While a run is under way, an urgent change hurries it instead (once per run)."""
        if self.planning:
            if self.urgent and not self.hurried:
                self.hurried = True
                out.cmds.append(HurryPlanning())
            return
        if self.dirty and not self.urgent and now < self.improve_at and not any(
                t.triggered for t in self.robots.values()):
            return  # only the improvement is due: it waits for a pause in the orders
        if self.dirty and self._ready():
            req = self.planning_request(now, quick=self.urgent)
            if req is not None:
                self.dirty = self.urgent = self.hurried = False
                self.planning, self.quick = True, req.quick
                self.stats["runs_quick" if req.quick else "runs_full"] += 1
                for t in self.robots.values():
                    t.triggered = False
                out.cmds.append(StartPlanning(req))

    def _ready(self) -> bool:
        """After a restart, wait (a few ticks) for the robots that hold plans to report."""
        if not self.restored or self.ticks > SETTLE_TICKS:
            return True
        return all(t.state is not None for t in self.robots.values()
                   if t.alive and t.plan is not None)

    def planning_request(self, now: float, quick: bool = False) -> PlanningRequest | None:
        """The problem as it stands: alive robots and every open task not yet at a stop.

        `quick`: something waits (an order, a lost robot's tasks); place it now and
        improve at the next tick."""
        views = []
        for t in self.robots.values():
            if not t.alive:
                continue
            plan, reached = t.driving()
            views.append(RobotView(
                robot_id=t.robot_id, kinematics=t.config.kinematics,
                footprint=t.config.footprint, pose=t.pose, plan=plan, reached=reached,
                lag=t.lag, priority=t.config.priority, triggered=t.triggered,
                home=(self.parks[t.robot_id].x, self.parks[t.robot_id].y),
                frozen=self.traffic.yields(t.robot_id, now)))
        if all(v.frozen for v in views):
            return None
        # A suspect robot's tasks stay its own until it is back or known to be gone.
        live = (task for task in self.book.open_tasks()
                if task.robot_id is None or not self.robots[task.robot_id].suspect)
        cfg = self.config.dispatcher
        chosen, self.pooled, self.pool_opens_at = within_horizon(
            live, len(views), cfg.horizon_tasks_per_robot, now, cfg.horizon_ahead_s)
        tasks = tuple(
            OpenTask(task.order_id, task.task_id, task.station, task.window, task.service_time,
                     task.robot_id, task.at_risk)
            for task in chosen)
        if quick:
            movers = quick_movers(views, tasks, self._station_xy)
            if movers is not None:
                views = [v if v.frozen or v.robot_id in movers
                         else dataclasses.replace(v, held=True) for v in views]
        self.rounds += 1
        return PlanningRequest(now, tuple(views), tasks, self.config.planner, self.clock.speed,
                               seed=self.seed + self.rounds,
                               observed_latency=self.latency[quick], quick=quick)

    def _station_xy(self, name: str) -> tuple[float, float]:
        x, y = self.roadmap.positions[self.roadmap.stations[name]]
        return float(x), float(y)

    def _plan_ready(self, ev: PlanReady, out: _Out) -> None:
        self.planning = False
        outcome = ev.outcome
        took = max(0.0, ev.now - outcome.now)
        seen = self.latency[self.quick]
        self.latency[self.quick] = took if seen == 0.0 else 0.7 * seen + 0.3 * took
        self.run_wall[self.quick].append(took / self.clock.speed)
        if self.quick:
            self.dirty = True  # the full run that improves on it, once orders pause
            self.improve_at = ev.now + IMPROVE_AFTER_WALL_S * self.clock.speed
            self.widened = {k for k in self.widened if _open(self.book.task(*k))}
            fresh = set(outcome.unserved) - self.widened
            if fresh:
                # The robots near it could not take it (a quick run plans only those):
                # all robots try now, once, not after a pause a stream may never leave.
                self.widened |= fresh
                self.improve_at = ev.now
        in_service: dict[TaskKey, float] = {}
        for task in self.book.open_tasks():
            if task.state == TaskState.IN_SERVICE and task.started_at is not None:
                in_service[task.key] = task.started_at + task.service_time
        placed: dict[TaskKey, tuple[str, float]] = {}
        sent_to: set[str] = set()
        staged: list[tuple[str, list[PlannedTask], Rebased]] = []
        held: set[TaskKey] = set()
        for rid, ro in outcome.robots.items():
            track = self.robots[rid]
            if not track.alive:
                continue
            live = [pt for pt in ro.tasks if _open(self.book.task(*pt.key))]
            if not ro.changed:
                for pt in live:
                    placed[pt.key] = (rid, pt.eta)
                continue
            rb = rebase(dataclasses.replace(ro, tasks=tuple(live)), track.state, ev.now,
                        in_service, delivery=DELIVERY_S * self.clock.speed)
            if rb is None or not rb.waypoints:
                self.stats["plans_not_rebased"] += 1
                self._trigger(rid, ev.now, force=True)
                # It keeps driving its current plan: those tasks stay its own this round.
                driven, _ = track.driving()
                if driven is not None:
                    held |= {(t.order_id, t.task_id) for t in driven.tasks}
                continue
            staged.append((rid, live, rb))
        for rid, live, rb in staged:
            keys = {(t.order_id, t.task_id) for t in rb.tasks}
            holders = {k: h for k in keys if (h := self._holder_elsewhere(k, rid)) is not None}
            contested = (keys & held) | set(holders)
            if contested:
                # It would take tasks from robots that still drive plans with them: both
                # might serve them. It gets its plan without them now, and they follow
                # once their holders report plans without them. Holding back its whole
                # plan instead left two robots trading tasks each waiting for the other.
                self.stats["plans_without_contested"] += 1
                for r in (rid, *holders.values()):
                    self._trigger(r, ev.now, force=True)
                rb = Rebased(rb.waypoints, [t for t in rb.tasks
                                            if (t.order_id, t.task_id) not in contested])
                keys -= contested
            plan = fitted(self._plan_maker(rid, ev.now), rb.waypoints, rb.tasks)
            if len(plan.tasks) < len(rb.tasks):
                self._trigger(rid, ev.now)  # cut to the horizon: plan the rest as it moves on
                keys = {(t.order_id, t.task_id) for t in plan.tasks}
            self._send(self.robots[rid], plan, out)
            sent_to.add(rid)
            etas = {p.key: p.eta for p in live}
            for key in keys:
                placed[key] = (rid, etas.get(key, math.nan))
        touched: set[str] = set()
        for task in list(self.book.open_tasks()):
            where = placed.get(task.key)
            note_unplaced(task, where is not None, outcome.unserved.get(task.key))
            if where is not None:
                rid, when = where
                if task.state in (TaskState.PENDING, TaskState.ASSIGNED):
                    changed = self.book.assign(task, rid, None if math.isnan(when) else when)
                    if changed:
                        out.ops.append(SaveTask(task))
                        touched.add(task.order_id)
            elif task.robot_id in sent_to and task.state == TaskState.ASSIGNED:
                # Its robot got a plan without it and nobody else has it: back to the pool,
                # and planned again (seen: a task the run took for served, as its robot
                # had reached the stop, waited pending with both robots idle until its
                # window closed, 590 fleet s).
                if self.book.unassign(task):
                    out.ops.append(SaveTask(task))
                    touched.add(task.order_id)
                    self.dirty = True
        for oid in sorted(touched):
            self._order_changed(oid, ev.now, out)
        self._apply(self.traffic.make_way(self.robots, outcome, ev.now), ev.now, out)
        self.traffic.expect(self.robots, outcome)
        if self.urgent:
            # orders came in while this run was under way: plan them now, not at the tick
            self._maybe_plan(ev.now, out)

    def _plan_maker(self, rid: str, now: float
                    ) -> Callable[[Sequence[Waypoint], Sequence[PlanTask]], Plan]:
        """Builds robot `rid`'s next plan from waypoints and tasks (for `fitted`)."""
        def make(waypoints: Sequence[Waypoint], tasks: Sequence[PlanTask]) -> Plan:
            return Plan(stamp=_stamp(now), robot_id=rid, plan_id=self.plan_id(rid),
                        revision=self.revision + 1, waypoints=list(waypoints),
                        tasks=list(tasks))
        return make

    def _holder_elsewhere(self, key: TaskKey, to: str) -> str | None:
        """The robot other than `to` that may still serve task `key`, if any.

        A task leaves robot A only once A's state names a plan without it, or A is
        known to be gone (not merely suspect)."""
        task = self.book.task(*key)
        if task is None:
            return None
        holder = task.robot_id or task.left
        if holder is None or holder == to:
            return None
        track = self.robots.get(holder)
        if track is None or (not track.alive and not track.suspect):
            return None
        return holder if track.suspect or track.holds(key) else None

    # --- status ----------------------------------------------------------------------------

    def fleet_status(self, now: float) -> FleetStatus:
        robots = []
        for t in self.robots.values():
            st = t.state
            robots.append(RobotSummary(
                robot_id=t.robot_id, alive=bool(t.alive), mode=st.mode if st else None,
                task_id=st.task_id if st else None,
                revision=t.plan.revision if t.plan else None))
        return FleetStatus(stamp=_stamp(now), fleet=self.config.fleet, clock=self.clock,
                           robots=robots, orders_by_state=self.book.counts_by_state(),
                           open_orders=open_orders_listed(self.book.open_orders()),
                           deadlocks_resolved=self.stats["deadlocks_resolved"],
                           deadlocks_unresolved=self.stats["deadlocks_unresolved"])


def open_orders_listed(orders: Iterable[OrderRecord]) -> list[OpenOrder]:
    """The open orders due first, as `fleet/status` lists them.

    Sorted on plain keys and only the first MAX_LISTED_ORDERS made into models: with a
    backlog of 1,000 orders, building them all each second held the loop for ms."""
    due: list[tuple[float, str, OrderRecord, list[TaskRecord]]] = []
    for o in orders:
        open_tasks = [t for t in o.tasks.values() if not t.state.final]
        if open_tasks:
            due.append((min(t.window.latest for t in open_tasks), o.order_id, o, open_tasks))
    rows = []
    for latest, _, o, open_tasks in heapq.nsmallest(MAX_LISTED_ORDERS, due,
                                                    key=lambda r: (_stamp(r[0]), r[1])):
        etas = [t.eta for t in open_tasks if t.eta is not None]
        rows.append(OpenOrder(
            order_id=o.order_id, state=o.state,
            robots=sorted({t.robot_id for t in open_tasks if t.robot_id}),
            eta=_stamp(max(etas)) if etas else None, due=_stamp(latest),
            accepted_at=_stamp(o.accepted_at)))
    return rows


def note_unplaced(task: TaskRecord, placed: bool, planner_reason: str | None) -> None:
    """Keep why the planner could not place a task, in case its window then closes."""
    if placed:
        if task.hint is not None and task.hint[0] != OutcomeCode.ROBOT_LOST:
            task.hint = None
        return
    if planner_reason is None:
        return
    code = (OutcomeCode.UNREACHABLE if planner_reason.startswith("unreachable")
            else OutcomeCode.NOT_SCHEDULABLE)
    task.hint = (code, f"the planner could not place it: {planner_reason}")


def _hold_ends(plan: Plan) -> list[tuple[int, PlanTask]]:
    """(index of the last waypoint of its hold, task) for each task, sorted by that index.

    The robot has left the hold (the task is over) once it reports that index reached.
    """
    wps = plan.waypoints
    out = []
    for pt in plan.tasks:
        end = pt.waypoint_index
        while end + 1 < len(wps) and _same_xy(wps[end], wps[end + 1]):
            end += 1
        out.append((max(end, pt.waypoint_index + 1), pt))
    return sorted(out, key=lambda e: e[0])


def _open(task: TaskRecord | None) -> bool:
    return task is not None and not task.state.final


def _same_xy(a: Waypoint, b: Waypoint) -> bool:
    return math.hypot(a.x - b.x, a.y - b.y) <= SAME_PLACE


def _stamp(t: float) -> float:
    return min(max(t, 0.0), 1e9)


def _wp(pose: Pose2D, t: float) -> Waypoint:
    return Waypoint(x=pose.x, y=pose.y, theta=pose.theta, t=_stamp(t))


def commands_of(kind: type[C], cmds: Iterable[Command]) -> list[C]:
    """The commands of one kind (tests and the shell's bookkeeping)."""
    return [c for c in cmds if isinstance(c, kind)]


__all__ = [
    "CancelRequested", "Command", "DispatcherCore", "Event", "MALFORMED_ORDER_ID",
    "OrderSubmitted", "Persist", "PlanFailed", "PlanReady", "PublishFleetStatus",
    "PublishPlan", "PublishStatus", "Reply", "RobotAppeared", "RobotEventReceived", "RobotLost",
    "RobotStateReceived", "StartPlanning", "HurryPlanning", "Tick", "commands_of",
]
