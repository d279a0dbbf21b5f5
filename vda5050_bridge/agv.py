"""A simulated VDA 5050 AGV, pure: `order` and `instantActions` in, `state` out.

A simple follower of the released base with the fleet's kinematics (`planner.motion`):
from each node it turns in place towards the next released node (rear first along an
edge with `orientation` pi), drives one rest-to-rest run to it, and there runs the
node's actions one after another: `pick`/`drop` for their `duration` parameter (the
task's service time, fleet s), reported RUNNING then FINISHED. It stops at the last
released node and waits for an update (6.6.2). Times are fleet seconds passed in by
the shell, so the AGV runs at the fleet's speed; positions are analytic in time.

Supported (the rest is refused as an error in the state or ignored): order and order
update (first node = the current decision point), cancelOrder (stops where it is; the
order's pending actions FAILED), startPause/stopPause (no new run or action starts),
stateRequest, factsheetRequest. A new order is taken only once the last one is done or
cancelled (6.6.3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from datetime import datetime

from planner.motion import RunProfile, rotation_time, wrap_angle
from schemas.config import RobotConfig
from vda5050.instant_map import (
    CANCEL_ORDER,
    FACTSHEET_REQUEST,
    START_PAUSE,
    STATE_REQUEST,
    STOP_PAUSE,
)
from vda5050.messages.common import VERSION, Action
from vda5050.messages.factsheet import (
    ActionScope,
    AgvAction,
    AgvActionParameter,
    AgvClass,
    AgvGeometry,
    AgvKinematic,
    Envelope2d,
    Factsheet,
    LoadSpecification,
    MaxStringLens,
    OptionalParameter,
    PhysicalParameters,
    PolygonPoint,
    ProtocolFeatures,
    ProtocolLimits,
    Support,
    Timing,
    TypeSpecification,
    ValueDataType,
)
from vda5050.messages.instant_actions import InstantActions
from vda5050.messages.order import Edge, Node, Order
from vda5050.messages.state import (
    ActionState,
    ActionStatus,
    AgvPosition,
    BatteryState,
    EdgeState,
    Error,
    ErrorLevel,
    ErrorReference,
    EStop,
    NodeState,
    OperatingMode,
    SafetyState,
    State,
    Velocity,
)
from vda5050.order_map import DROP, OPTIONAL_FIELDS, PICK
from vda5050.topics import HeaderDict, HeaderStamper, Topic

SERVICE_KEY = "duration"
FINISHED_KEEP = 4096
MAX_ERRORS = 16
SAME_POINT_M = 1e-3
INSTANTS = (CANCEL_ORDER, START_PAUSE, STOP_PAUSE, STATE_REQUEST, FACTSHEET_REQUEST)


@dataclass
class _Run:
    """Turn in place from `theta0` to `theta1`, then drive `profile` from (x0, y0) to (x1, y1)."""

    t0: float
    x0: float
    y0: float
    theta0: float
    x1: float
    y1: float
    theta1: float
    turn_s: float
    profile: RunProfile
    reverse: bool
    nodes: int = 1
    """Nodes this run reaches: the ones before the last it drives through, one straight run."""
    passes: tuple[float, ...] = ()
    """Distance along the run of each node driven through (all but the last)."""

    @property
    def end(self) -> float:
        return self.t0 + self.turn_s + self.profile.duration

    def at(self, t: float) -> tuple[float, float, float, float]:
        """(x, y, theta, signed speed) at fleet time t."""
        dt = t - self.t0
        if dt < self.turn_s:
            frac = dt / self.turn_s if self.turn_s > 0 else 1.0
            return self.x0, self.y0, self.theta0 + wrap_angle(self.theta1 - self.theta0) * frac, 0.0
        s, v = self.profile.at(dt - self.turn_s)
        L = self.profile.length
        f = s / L if L > 0 else 1.0
        return (self.x0 + (self.x1 - self.x0) * f, self.y0 + (self.y1 - self.y0) * f,
                self.theta1, -v if self.reverse else v)


def _duration(action: Action) -> float:
    """The `duration` parameter in fleet s; 0 when absent or not a finite number >= 0."""
    dur = next((p.value for p in action.actionParameters or () if p.key == SERVICE_KEY), 0.0)
    if isinstance(dur, int | float) and math.isfinite(dur) and dur >= 0:
        return float(dur)
    return 0.0


@dataclass
class _Service:
    action_id: str
    end: float


@dataclass
class SimAgv:
    """One AGV; `tick(t)` advances it, `state(now)` reports it."""

    robot: RobotConfig
    map_id: str
    x: float
    y: float
    theta: float
    t: float
    manufacturer: str = ""
    serial_number: str = ""
    stamper: HeaderStamper = field(init=False)
    order_id: str = ""
    order_update_id: int = 0
    last_node_id: str = ""
    last_node_seq: int = 0
    nodes: list[Node] = field(default_factory=list)  # not yet reached, in order
    edges: list[Edge] = field(default_factory=list)  # not yet traversed
    actions: dict[str, ActionState] = field(default_factory=dict)
    pending: list[Action] = field(default_factory=list)  # of the node reached, to run
    run: _Run | None = None
    service: _Service | None = None
    paused: bool = False
    errors: list[Error] = field(default_factory=list)
    _ready: float = 0.0
    _speed: float = 0.0
    want_factsheet: bool = False
    finished_ids: dict[str, None] = field(default_factory=dict)
    """Task actions done, across orders (bounded): actionIds are unique (6.6), so one sent
    again is reported FINISHED at once and not served twice."""

    def __post_init__(self) -> None:
        if not self.manufacturer or not self.serial_number:
            self.manufacturer, self.serial_number = self.robot.vda_identity()
        self.stamper = HeaderStamper(self.manufacturer, self.serial_number)
        self._ready = self.t

    # -- inputs ---------------------------------------------------------------------

    def _error(self, kind: str, text: str, ref: tuple[str, str] | None = None) -> None:
        refs = [ErrorReference(referenceKey=ref[0], referenceValue=ref[1])] if ref else None
        self.errors = [*self.errors, Error(errorType=kind, errorDescription=text[:500],
                                           errorReferences=refs,
                                           errorLevel=ErrorLevel.WARNING)][-MAX_ERRORS:]

    def _busy(self) -> bool:
        return bool(self.nodes or self.pending or self.run or self.service)

    def on_order(self, order: Order) -> bool:
        """Take an order or an update; False (and an error in the state) if refused."""
        if order.orderId == self.order_id:
            if order.orderUpdateId <= self.order_update_id:
                return False  # a duplicate (6.6.4): nothing to do
            first = order.nodes[0] if order.nodes else None
            released_now = [n for n in self.nodes if n.released]
            decision = released_now[-1] if released_now else None
            here = (self.last_node_id, self.last_node_seq)
            ok = first is not None and (
                (decision is not None and (first.nodeId, first.sequenceId)
                 == (decision.nodeId, decision.sequenceId))
                or (decision is None and (first.nodeId, first.sequenceId) == here))
            if not ok:
                self._error("orderUpdateError", f"update {order.orderUpdateId} does not start "
                            "at the decision point", ("orderId", order.orderId))
                return False
            self.order_update_id = order.orderUpdateId
            released = [n for n in self.nodes if n.released]
            self.nodes = released + [n for n in order.nodes[1:]]
            self.edges = [e for e in self.edges if e.released] + list(order.edges)
            self._add_actions(order.nodes[1:])
            # The horizon may change freely (6.6.2): actions it no longer holds are gone.
            ahead = {a.actionId for n in self.nodes for a in n.actions} | {
                a.actionId for a in self.pending}
            self.actions = {k: v for k, v in self.actions.items()
                            if v.actionStatus is not ActionStatus.WAITING or k in ahead}
            return True
        if self._busy():
            self._error("orderError", f"order {order.orderId} while {self.order_id} is active",
                        ("orderId", order.orderId))
            return False
        self.order_id, self.order_update_id = order.orderId, order.orderUpdateId
        self.nodes, self.edges = list(order.nodes), list(order.edges)
        self.actions = {}
        self.errors = []
        self._add_actions(order.nodes)
        return True

    def _add_actions(self, nodes: list[Node]) -> None:
        for n in nodes:
            for a in n.actions:
                done = a.actionId in self.finished_ids
                self.actions.setdefault(a.actionId, ActionState(
                    actionId=a.actionId, actionType=a.actionType,
                    actionStatus=ActionStatus.FINISHED if done else ActionStatus.WAITING,
                    resultDescription="already done" if done else None))

    def _set(self, action_id: str, status: ActionStatus, result: str | None = None) -> None:
        old = self.actions.get(action_id)
        if old is not None:
            self.actions[action_id] = old.model_copy(
                update={"actionStatus": status, "resultDescription": result})

    def on_instant(self, msg: InstantActions, t: float) -> None:
        for a in msg.actions:
            self.actions[a.actionId] = ActionState(actionId=a.actionId, actionType=a.actionType,
                                                   actionStatus=ActionStatus.RUNNING)
            if a.actionType == CANCEL_ORDER:
                self._cancel(t)
            elif a.actionType == START_PAUSE:
                self.paused = True
            elif a.actionType == STOP_PAUSE:
                self.paused = False
            elif a.actionType == FACTSHEET_REQUEST:
                self.want_factsheet = True
            elif a.actionType != STATE_REQUEST:
                self._set(a.actionId, ActionStatus.FAILED, f"{a.actionType} not supported")
                continue
            self._set(a.actionId, ActionStatus.FINISHED)

    def _cancel(self, t: float) -> None:
        self.tick(t)
        if self.run is not None:
            # Stop where it is now: a simulated AGV may halt at once.
            self.x, self.y, self.theta, _ = self.run.at(t)
            self.run = None
        self.service = None
        self._speed = 0.0
        for aid, st in list(self.actions.items()):
            if st.actionType not in INSTANTS and st.actionStatus not in (
                    ActionStatus.FINISHED, ActionStatus.FAILED):
                self._set(aid, ActionStatus.FAILED, "order cancelled")
        self.nodes, self.edges, self.pending = [], [], []
        self._ready = t

    # -- motion -----------------------------------------------------------------------

    def tick(self, t: float) -> bool:
        """Advance to fleet time `t`; True when something a state reports changed."""
        changed = False
        while True:
            if self.service is not None:
                if t < self.service.end:
                    break
                self._end_service(self.service)
            elif self.run is not None:
                changed |= self._pass_nodes(self.run, t)
                if t < self.run.end:
                    break
                self._end_run(self.run)
            elif self.paused or not self._start_next(max(self._ready, self.t)):
                break
            changed = True
        self.t = t
        if self.run is None and self.service is None:
            self._ready = t  # idle: whatever comes next starts now, not in the past
        return changed

    def _end_service(self, service: _Service) -> None:
        self._set(service.action_id, ActionStatus.FINISHED)
        self.finished_ids[service.action_id] = None
        while len(self.finished_ids) > FINISHED_KEEP:
            self.finished_ids.pop(next(iter(self.finished_ids)))
        self._ready = service.end
        self.service = None

    def _pass_nodes(self, run: _Run, t: float) -> bool:
        """Arrive at the nodes the run has driven through by `t` (no actions on them)."""
        if not run.passes:
            return False
        covered = run.profile.at(t - run.t0 - run.turn_s)[0] if (
            t >= run.t0 + run.turn_s) else 0.0
        passed = False
        while run.passes and covered >= run.passes[0]:
            run.passes = run.passes[1:]
            run.nodes -= 1
            self._arrive()
            passed = True
        return passed

    def _end_run(self, run: _Run) -> None:
        self.x, self.y, self.theta = run.x1, run.y1, run.theta1
        self._ready = run.end
        self.run = None
        self._arrive()

    def _start_next(self, start: float) -> bool:
        """Start the node's next action, else the run to the next released node; False
        when there is neither."""
        if self.pending:
            a = self.pending.pop(0)
            if a.actionType in (PICK, DROP):
                self._set(a.actionId, ActionStatus.RUNNING)
                self.service = _Service(a.actionId, start + _duration(a))
            else:
                self._set(a.actionId, ActionStatus.FAILED, f"{a.actionType} not supported")
            return True
        if self.nodes and self.nodes[0].released:
            self.run = self._run_to(self.nodes[0], start)
            return True
        return False

    def _reverse(self, node: Node) -> bool:
        edge = next((e for e in self.edges if e.endNodeId == node.nodeId and e.released), None)
        return edge is not None and edge.orientation is not None and abs(
            abs(edge.orientation) - math.pi) < 1e-6

    def _run_to(self, node: Node, t0: float) -> _Run:
        """One rest-to-rest run: to `node`, and on through the released nodes after it that
        lie straight ahead with no action, as the plan's motion model drives (a stop costs
        time the reservations did not plan)."""
        pos = node.nodePosition
        x1, y1 = (pos.x, pos.y) if pos is not None else (self.x, self.y)
        reverse = self._reverse(node)
        dist = math.hypot(x1 - self.x, y1 - self.y)
        passes: list[float] = []
        if dist >= SAME_POINT_M and not node.actions:
            ux, uy = (x1 - self.x) / dist, (y1 - self.y) / dist
            for nxt in self.nodes[1:]:
                p = nxt.nodePosition
                if not nxt.released or p is None or self._reverse(nxt) != reverse:
                    break
                d = math.hypot(p.x - x1, p.y - y1)
                if d < SAME_POINT_M or abs((p.x - x1) * uy - (p.y - y1) * ux) > 1e-3 or (
                        (p.x - x1) * ux + (p.y - y1) * uy) <= 0:
                    break
                passes.append(dist)
                x1, y1, dist = p.x, p.y, dist + d
                if nxt.actions:
                    break
        kin = self.robot.kinematics
        if dist < SAME_POINT_M:
            heading = self.theta
        else:
            heading = math.atan2(y1 - self.y, x1 - self.x) + (math.pi if reverse else 0.0)
            heading = wrap_angle(heading)
        turn = rotation_time(heading - self.theta, kin) if dist >= SAME_POINT_M else 0.0
        return _Run(t0, self.x, self.y, self.theta, x1, y1, heading, turn,
                    RunProfile.build(dist, 0.0, kin), reverse, len(passes) + 1, tuple(passes))

    def _arrive(self) -> None:
        node = self.nodes.pop(0)
        self.last_node_id, self.last_node_seq = node.nodeId, node.sequenceId
        self.edges = [e for e in self.edges if e.sequenceId > node.sequenceId]
        self.pending = [a for a in node.actions
                        if self.actions.get(a.actionId) is not None
                        and self.actions[a.actionId].actionStatus is ActionStatus.WAITING]

    # -- outputs ------------------------------------------------------------------------

    def pose(self, t: float) -> tuple[float, float, float, float]:
        if self.run is not None:
            return self.run.at(t)
        return self.x, self.y, self.theta, 0.0

    def state(self, t: float, wall: datetime) -> State:
        x, y, theta, v = self.pose(t)
        driving = self.run is not None  # 6.10.6: driving and/or rotating
        return State(
            **self.stamper.stamp(Topic.STATE, wall).fields(),
            orderId=self.order_id, orderUpdateId=self.order_update_id,
            lastNodeId=self.last_node_id, lastNodeSequenceId=self.last_node_seq,
            driving=driving, paused=self.paused,
            newBaseRequest=bool(self.nodes) and not any(n.released for n in self.nodes),
            operatingMode=OperatingMode.AUTOMATIC,
            nodeStates=[NodeState(nodeId=n.nodeId, sequenceId=n.sequenceId, released=n.released,
                                  nodePosition=n.nodePosition) for n in self.nodes],
            edgeStates=[EdgeState(edgeId=e.edgeId, sequenceId=e.sequenceId, released=e.released)
                        for e in self.edges],
            agvPosition=AgvPosition(x=x, y=y, theta=wrap_angle(theta), mapId=self.map_id,
                                    positionInitialized=True),
            velocity=Velocity(vx=v, vy=0.0, omega=0.0),
            actionStates=list(self.actions.values()),
            batteryState=BatteryState(batteryCharge=100.0, charging=False),
            errors=list(self.errors),
            safetyState=SafetyState(eStop=EStop.NONE, fieldViolation=False))

    def factsheet(self, wall: datetime) -> Factsheet:
        return factsheet(self.robot, self.manufacturer, self.serial_number,
                         self.stamper.stamp(Topic.FACTSHEET, wall).fields())


def factsheet(robot: RobotConfig, manufacturer: str, serial: str,
              header: HeaderDict) -> Factsheet:
    """What our simulated robot can do: the config's kinematics and footprint."""
    kin, fp = robot.kinematics, robot.footprint
    if fp.shape == "circle":
        r = fp.radius
        length = width = 2 * r
        outline = [PolygonPoint(x=r * math.cos(a), y=r * math.sin(a))
                   for a in (i * math.pi / 8 for i in range(16))]
        # A circle's inscribed 16-gon: inside the footprint, as check_factsheet wants.
    else:
        length, width = fp.length, fp.width
        hx, hy = length / 2, width / 2
        outline = [PolygonPoint(x=-hx, y=-hy), PolygonPoint(x=hx, y=-hy),
                   PolygonPoint(x=hx, y=hy), PolygonPoint(x=-hx, y=hy)]
    task_params = [AgvActionParameter(key=k, valueDataType=ValueDataType.STRING)
                   for k in ("stationType", "loadType")] + [
        AgvActionParameter(key=SERVICE_KEY, valueDataType=ValueDataType.NUMBER,
                           description="service time in fleet seconds", isOptional=True)]
    actions = [AgvAction(actionType=a, actionScopes=[ActionScope.NODE],
                         actionParameters=task_params) for a in (PICK, DROP)]
    actions += [AgvAction(actionType=a, actionScopes=[ActionScope.INSTANT]) for a in INSTANTS]
    return Factsheet(
        headerId=header["headerId"], timestamp=header["timestamp"], version=VERSION,
        manufacturer=manufacturer, serialNumber=serial,
        typeSpecification=TypeSpecification(
            seriesName="antfleet-sim", agvKinematic=AgvKinematic.DIFF,
            agvClass=AgvClass.CARRIER, maxLoadMass=0.0, localizationTypes=["NATURAL"],
            navigationTypes=["AUTONOMOUS"]),
        physicalParameters=PhysicalParameters(
            speedMin=0.0, speedMax=kin.max_speed, angularSpeedMax=kin.rotation_rate,
            accelerationMax=kin.max_accel, decelerationMax=kin.max_decel,
            heightMax=0.5, width=width, length=length),
        protocolLimits=ProtocolLimits(maxStringLens=MaxStringLens(), maxArrayLens={},
                                      timing=Timing(minOrderInterval=0.0,
                                                    minStateInterval=0.0)),
        protocolFeatures=ProtocolFeatures(
            optionalParameters=[OptionalParameter(parameter=p, support=Support.SUPPORTED)
                                for p in OPTIONAL_FIELDS],
            agvActions=actions),
        agvGeometry=AgvGeometry(envelopes2d=[Envelope2d(set="mechanical",
                                                        polygonPoints=outline)]),
        loadSpecification=LoadSpecification())


__all__ = ["SERVICE_KEY", "SimAgv", "factsheet"]
