"""Plan -> `order`: stops become nodes, legs edges; base, horizon and stitching (6.6).

A plan's waypoints are grouped into **stops**: consecutive waypoints at one position
(a hold or a service repeats the position with a later `t`) are one node. A node's id
is its position in millimetres (`n12.500_-3.000`), so a position keeps its id across
plans and revisions, and a revisited position gets the same id with another
`sequenceId` (6.6.2: sequenceIds tell repeated nodes apart). The node's `theta` is the
heading the robot holds when it leaves the stop; the edge into a stop reached rear
first (`Waypoint.reverse`) has `orientation` pi, tangential: driven backwards.

Node k of an order has sequenceId `2k` (edges odd, `2k - 1` into node k), counted from
the order's first node; an update keeps the numbers (6.6.2, Figure 7). Each task of the
plan is a HARD `pick` (or `drop`) action on its stop's node, with actionId
`<order_id>:<task_id>` (`:` never occurs in an antfleet id, and task ids are only
unique within their order), so its actionState maps back to the task.

The base is released up to a waypoint index that the caller grants (the
reservations: `granted_base_end`), at most `max_release_nodes` further per message;
later stops are the horizon, at most `max_horizon_nodes` of them. `stitch` extends
the base of the order sent: same orderId, orderUpdateId + 1, the previous decision
point as first node, unchanged. A new plan revision is stitched too when it drives
the remaining base unchanged; otherwise (another route, different actions on a
released node, a wait before the decision point) `base_change` says why, and
`replace_order` gives the cancelOrder and the new order the spec asks for (6.6.3).

A moving robot's new plan starts at a lead point a little ahead of it, between two
nodes; when that point lies on a released edge the robot is driving, the plan is
aligned from the edge's start node, so a replan while driving is stitched, not a
cancel and a stop. `removed_work` names the task actions of the order that a new
plan drops: the bridge cancels for those too (see its docstring for why).
"""

from __future__ import annotations

import math
import re
from bisect import bisect_right
from collections.abc import Collection
from dataclasses import dataclass, replace
from typing import Annotated

from pydantic import Field

from schemas.common import ID_MAX_LENGTH, StrictModel
from schemas.robot import Plan, PlanTask
from vda5050.errors import BaseChanged, PlanNotMappable
from vda5050.instant_map import cancel_order
from vda5050.messages.common import (
    UINT32_MAX,
    Action,
    ActionParameter,
    BlockingType,
    NodePosition,
)
from vda5050.messages.instant_actions import InstantActions
from vda5050.messages.order import Edge, Node, Order, OrientationType
from vda5050.topics import HeaderFields

# The optional fields (6.1.1) an order may carry, by the factsheet's parameter names:
# the AGV must list them as supported (factsheet_check).
OPTIONAL_FIELDS = (
    "order.nodes.nodePosition",
    "order.nodes.nodePosition.theta",
    "order.nodes.nodePosition.allowedDeviationXY",  # a new order's first node (or all)
    "order.nodes.nodePosition.allowedDeviationTheta",  # a new order's first node
    "order.edges.orientation",  # legs driven rear first
    "order.edges.orientationType",
)
ACTION_ID_SEPARATOR = ":"
_ID = re.compile(rf"^[A-Za-z0-9_.-]{{1,{ID_MAX_LENGTH}}}$")  # schemas.common.Id
PICK = "pick"
DROP = "drop"


class OrderSettings(StrictModel):
    """How plans become orders for one fleet (its map, the stations' kind)."""

    map_id: Annotated[str, Field(min_length=1, max_length=256)] = "antfleet"
    station_type: Annotated[str, Field(min_length=1, max_length=256)] = "floor"
    load_type: Annotated[str, Field(min_length=1, max_length=256)] = "default"
    # The first node of a new order is where the robot stands, or stood when the plan
    # was made (6.6.3.1): it counts as reached within the agent's plan start tolerance.
    start_deviation_xy: Annotated[float, Field(ge=0.0, le=100.0, allow_inf_nan=False)] = 0.75
    start_deviation_theta: Annotated[float, Field(ge=0.0, le=math.pi, allow_inf_nan=False)] = (
        math.pi)
    node_deviation_xy: Annotated[float, Field(ge=0.0, le=100.0, allow_inf_nan=False)] | None = (
        None)
    """allowedDeviationXY of the other nodes; None: the AGV's own tolerance."""
    max_horizon_nodes: Annotated[int, Field(ge=0, le=10_000)] = 100
    max_release_nodes: Annotated[int, Field(ge=1, le=10_000)] = 200
    """Nodes one message releases at most after its first: a robot late on a long plan
    would otherwise get all of it at once (5,000 waypoints are megabytes of order)."""
    service_time_key: Annotated[str, Field(min_length=1, max_length=64)] | None = None
    """Action parameter carrying the task's service time in s (our simulated agent's
    `duration`); None: not sent, the AGV takes the time its pick takes."""


@dataclass(frozen=True)
class Stop:
    """Consecutive plan waypoints `first..last` at one position: one VDA node."""

    node_id: str
    x: float
    y: float
    theta: float
    first: int
    last: int
    reverse: bool
    """The leg into this stop is driven rear first."""
    arrive_t: float
    leave_t: float
    tasks: tuple[PlanTask, ...]


MAX_COORDINATE_M = 1e9  # far past any map; keeps the millimetre ids exact integers


def _mm(v: float) -> str:
    if not abs(v) <= MAX_COORDINATE_M:
        raise PlanNotMappable(f"coordinate {v:g} m is past {MAX_COORDINATE_M:g} m")
    m = round(v * 1000)
    sign = "-" if m < 0 else ""
    m = abs(m)
    return f"{sign}{m // 1000}.{m % 1000:03d}"


def node_id(x: float, y: float) -> str:
    """A position's node id, in millimetres: `n12.500_-3.000`."""
    return f"n{_mm(x)}_{_mm(y)}"


def edge_id(start: str, end: str) -> str:
    return f"{start}-{end}"


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def route(plan: Plan) -> tuple[Stop, ...]:
    """The plan's stops in driving order."""
    stops: list[Stop] = []
    wps = plan.waypoints
    by_wp: dict[int, list[PlanTask]] = {}
    for task in plan.tasks:
        by_wp.setdefault(task.waypoint_index, []).append(task)
    i = 0
    while i < len(wps):
        nid = node_id(wps[i].x, wps[i].y)
        j = i
        while j + 1 < len(wps) and node_id(wps[j + 1].x, wps[j + 1].y) == nid:
            j += 1
        tasks = tuple(t for k in range(i, j + 1) for t in by_wp.get(k, ()))
        stops.append(Stop(nid, wps[i].x, wps[i].y, _wrap(wps[j].theta), i, j,
                          bool(stops) and wps[i].reverse, wps[i].t, wps[j].t, tasks))
        i = j + 1
    return tuple(stops)


def stop_of(stops: tuple[Stop, ...], waypoint_index: int) -> int:
    """Index of the stop that holds `waypoint_index`."""
    return bisect_right([s.first for s in stops], waypoint_index) - 1


def granted_base_end(plan: Plan, now: float, lookahead_s: float) -> int:
    """The waypoint up to which the base may be released at fleet time `now`.

    The robot may drive on to the first stop it may not leave by `now + lookahead_s`
    (a reservation hold, a service, or the plan's end) and must wait there; the stops
    before it are released. The lookahead lets the base grow before the robot reaches
    the decision point, so it does not brake there (6.6.2).
    """
    stops = route(plan)
    if not stops:
        raise PlanNotMappable(f"plan {plan.plan_id!r} rev {plan.revision} has no waypoints")
    for s in stops:
        if s.leave_t > now + lookahead_s:
            return s.last
    return stops[-1].last


def action_id(order_id: str, task_id: str) -> str:
    return f"{order_id}{ACTION_ID_SEPARATOR}{task_id}"


def task_of_action(action: str) -> tuple[str, str] | None:
    """(order_id, task_id) of a task action's id; None for any other action (instant ones)."""
    order, sep, task = action.partition(ACTION_ID_SEPARATOR)
    if not sep or not _ID.match(order) or not _ID.match(task):
        return None
    return order, task


def order_id_for(plan: Plan) -> str:
    """A new order's id: the plan's id and the revision it starts from."""
    return f"{plan.plan_id}.{plan.revision}"


@dataclass(frozen=True)
class OrderTrack:
    """What the AGV holds of an order: the plan it follows and every node sent.

    `nodes[k]` is `stops[k]`'s node (sequenceId `nodes[0].sequenceId + 2k`), from the
    first stop of the plan followed to the end of the horizon last sent; `decision`
    is the index of the last released one (the decision point)."""

    order_id: str
    order_update_id: int
    plan_id: str
    revision: int
    stops: tuple[Stop, ...]
    nodes: tuple[Node, ...]
    decision: int

    @property
    def decision_node(self) -> Node:
        return self.nodes[self.decision]

    @property
    def base_end(self) -> int:
        """The last waypoint of the plan followed that is released."""
        return self.stops[self.decision].last

    def stop_at(self, sequence_id: int, node: str) -> Stop | None:
        """The stop a state's `lastNodeSequenceId`/`lastNodeId` names, if this order has it."""
        k, odd = divmod(sequence_id - self.nodes[0].sequenceId, 2)
        if odd or not 0 <= k < len(self.nodes) or self.nodes[k].nodeId != node:
            return None
        return self.stops[k]


def _actions(stop: Stop, settings: OrderSettings, drops: Collection[str]) -> list[Action]:
    out = []
    for task in stop.tasks:
        aid = action_id(task.order_id, task.task_id)
        params = [ActionParameter(key="stationType", value=settings.station_type),
                  ActionParameter(key="loadType", value=settings.load_type)]
        if settings.service_time_key is not None:
            params.append(ActionParameter(key=settings.service_time_key,
                                          value=task.service_time))
        out.append(Action(actionType=DROP if aid in drops else PICK, actionId=aid,
                          blockingType=BlockingType.HARD, actionParameters=params))
    return out


def _node(stop: Stop, seq: int, released: bool, settings: OrderSettings,
          drops: Collection[str], first: bool) -> Node:
    pos = NodePosition(
        x=stop.x, y=stop.y, theta=stop.theta, mapId=settings.map_id,
        allowedDeviationXY=settings.start_deviation_xy if first else settings.node_deviation_xy,
        allowedDeviationTheta=settings.start_deviation_theta if first else None)
    return Node(nodeId=stop.node_id, sequenceId=seq, released=released, nodePosition=pos,
                actions=_actions(stop, settings, drops))


def _edge(a: Stop, b: Stop, seq: int, released: bool) -> Edge:
    return Edge(edgeId=edge_id(a.node_id, b.node_id), sequenceId=seq, released=released,
                startNodeId=a.node_id, endNodeId=b.node_id,
                orientation=math.pi if b.reverse else None,
                orientationType=OrientationType.TANGENTIAL if b.reverse else None,
                actions=[])


def _base_stop(plan: Plan, stops: tuple[Stop, ...], base_end: int) -> int:
    if not stops:
        raise PlanNotMappable(f"plan {plan.plan_id!r} rev {plan.revision} has no waypoints")
    if not 0 <= base_end < len(plan.waypoints):
        raise PlanNotMappable(f"plan {plan.plan_id!r} rev {plan.revision}: base end "
                              f"{base_end} is not a waypoint (0..{len(plan.waypoints) - 1})")
    return stop_of(stops, base_end)


def new_order(plan: Plan, base_end: int, header: HeaderFields, settings: OrderSettings,
              drops: Collection[str] = ()) -> tuple[Order, OrderTrack]:
    """A new order for `plan`, released up to waypoint `base_end`.

    `drops`: the action ids (`action_id(order, task)`) that are drops; every other
    task is a pick (antfleet tasks carry no load semantics of their own).
    """
    stops = route(plan)
    b = min(_base_stop(plan, stops, base_end), settings.max_release_nodes)
    end = min(len(stops), b + 1 + settings.max_horizon_nodes)
    nodes = tuple(_node(stops[k], 2 * k, k <= b, settings, drops, k == 0) for k in range(end))
    edges = [_edge(stops[k - 1], stops[k], 2 * k - 1, k <= b) for k in range(1, end)]
    oid = order_id_for(plan)
    order = Order(**header.fields(), orderId=oid, orderUpdateId=0, nodes=list(nodes),
                  edges=edges)
    return order, OrderTrack(oid, 0, plan.plan_id, plan.revision, stops, nodes, b)


@dataclass(frozen=True)
class _Alignment:
    stops: tuple[Stop, ...]
    anchor: int  # index in track.nodes of stops[0]


HOLD_S = 1e-3  # fleet s: a stop left later than reached by more than this is a wait
ON_EDGE_M = 0.01  # a lead point this near a released edge lies on it (ids are in mm)
# How far ahead of the AGV's last node a new plan may start and still continue the base:
# the dispatcher starts a moving robot's plan LEAD_M (0.4 m) plus up to 0.3 m past its
# last report, which itself may be an edge (0.5 m) past its last node. Further ahead, a
# loop in the base could be taken for the plan's start.
AHEAD_M = 1.5


def _last_index(track: OrderTrack, last_node_sequence_id: int | None) -> int:
    """Index in track.nodes of the AGV's last node (0 before any state of this order)."""
    if last_node_sequence_id is None:
        return 0
    return max((last_node_sequence_id - track.nodes[0].sequenceId) // 2, 0)


def _near(track: OrderTrack, candidates: list[int], last_node_sequence_id: int | None
          ) -> list[int]:
    """`candidates` (node indices) the plan may start from, nearest the AGV first: its
    last node or behind it (the dispatcher's view lags), then ahead of it along the base
    by at most AHEAD_M (the dispatcher leads a moving robot)."""
    k = _last_index(track, last_node_sequence_id)
    behind = sorted((i for i in candidates if i <= k), reverse=True)
    ahead = []
    for i in sorted(i for i in candidates if i > k):
        run = sum(math.hypot(track.stops[j + 1].x - track.stops[j].x,
                             track.stops[j + 1].y - track.stops[j].y) for j in range(k, i))
        if run <= AHEAD_M:
            ahead.append(i)
    return behind + ahead


def _on_edge(p: Stop, a: Stop, b: Stop) -> bool:
    dx, dy = b.x - a.x, b.y - a.y
    seg2 = dx * dx + dy * dy
    if seg2 <= 0.0:
        return False
    f = ((p.x - a.x) * dx + (p.y - a.y) * dy) / seg2
    return -1e-9 <= f <= 1.0 + 1e-9 and math.hypot(
        a.x + f * dx - p.x, a.y + f * dy - p.y) <= ON_EDGE_M


def _lead_edges(track: OrderTrack, stops: tuple[Stop, ...]) -> list[int]:
    """Released edges nodes[i] -> nodes[i+1] that the plan's first stop lies on, with
    nodes[i+1] the plan's second stop: a moving robot's plan starts at a lead point
    ahead of it (dispatcher `scheduler.LEAD_M`), between two nodes."""
    if len(stops) < 2 or stops[0].tasks:
        return []
    return [i for i in range(track.decision)
            if track.nodes[i + 1].nodeId == stops[1].node_id
            and _on_edge(stops[0], track.stops[i], track.stops[i + 1])]


def _align(track: OrderTrack, plan: Plan, base_end: int,
           last_node_sequence_id: int | None) -> _Alignment | str:
    if plan.plan_id == track.plan_id and plan.revision == track.revision:
        stops, anchors, leads = track.stops, [0], []
    else:
        stops = route(plan)
        if not stops:
            return "the new plan has no waypoints"
        # With a loop in the base a node occurs twice: the occurrence nearest the AGV
        # is meant.
        anchors = _near(track, [i for i in range(track.decision + 1)
                                if track.nodes[i].nodeId == stops[0].node_id],
                        last_node_sequence_id)
        leads = _near(track, _lead_edges(track, stops), last_node_sequence_id)
        if not anchors and not leads:
            return (f"the new plan starts at {stops[0].node_id}, not on the released base "
                    f"({track.nodes[0].nodeId} .. {track.decision_node.nodeId}) near the AGV")
    b = _base_stop(plan, stops, base_end)
    reason = ""
    tries = [(stops, i) for i in anchors] + [(_as_node(stops, track, i), i) for i in leads]
    for cand, anchor in tries:
        reason = _mismatch(track, cand, anchor, b, last_node_sequence_id)
        if not reason:
            return _Alignment(cand, anchor)
    return reason


def _as_node(stops: tuple[Stop, ...], track: OrderTrack, i: int) -> tuple[Stop, ...]:
    """`stops` with the lead point standing for node i, the start of the edge it lies on:
    the order keeps that node (and the track its position), the plan its waypoints."""
    node = track.stops[i]
    return (replace(stops[0], node_id=node.node_id, x=node.x, y=node.y), *stops[1:])


def _mismatch(track: OrderTrack, stops: tuple[Stop, ...], anchor: int, b: int,
              last_node_sequence_id: int | None) -> str:
    dec = track.decision_node
    for j in range(track.decision - anchor + 1):
        sent = track.nodes[anchor + j]
        if j >= len(stops):
            return (f"the new plan ends at {stops[-1].node_id} before the released decision "
                    f"point {dec.nodeId} (sequenceId {dec.sequenceId})")
        if stops[j].node_id != sent.nodeId:
            return (f"the new plan leaves the released base at {sent.nodeId} (sequenceId "
                    f"{sent.sequenceId}) for {stops[j].node_id}")
        ahead = last_node_sequence_id is None or sent.sequenceId > last_node_sequence_id
        if (j > 0 or last_node_sequence_id is not None) and ahead:
            have = sorted(a.actionId for a in sent.actions)
            want = sorted(action_id(t.order_id, t.task_id) for t in stops[j].tasks)
            if have != want:
                return (f"the actions on released node {sent.nodeId} (sequenceId "
                        f"{sent.sequenceId}) change from {have} to {want}")
    # The base reaches past what the new plan grants (`b`): harmless where the plan only
    # drives through, since the AGV arrives no sooner than driving there; a wait it
    # would drive past (a reservation hold) is a change. A stop with tasks waits for
    # its actions, which the loop above compared.
    for s in stops[max(b, 0):track.decision - anchor]:
        if s.leave_t - s.arrive_t > HOLD_S and not s.tasks:
            return (f"the new plan holds at {s.node_id} (waypoint {s.first}, until t "
                    f"{s.leave_t:.1f}) before the released decision point {dec.nodeId} "
                    f"(sequenceId {dec.sequenceId})")
    return ""


def removed_work(track: OrderTrack, plan: Plan, ended: Collection[str] = ()) -> list[str]:
    """The task actions of `track`'s order that `plan` no longer holds and that have not
    ended (`ended`: the actionIds the AGV reported FINISHED or FAILED in this order).

    Base or horizon alike: the spec takes nothing back from the base but by cancelOrder
    (6.6.2, 6.6.3), and an update that leaves out a horizon action does not end it: the
    AGV holds the horizon's action states too (6.6.2, Figure 8 steps 3 and 9: states
    are appended on an update) and may report it WAITING for good, which reads as an
    order still running. Only cancelOrder ends such an action, FAILED (6.6.3)."""
    keep = {action_id(t.order_id, t.task_id) for t in plan.tasks}
    return sorted({a.actionId for n in track.nodes for a in n.actions
                   if task_of_action(a.actionId) is not None
                   and a.actionId not in keep and a.actionId not in ended})


def base_change(track: OrderTrack, plan: Plan, base_end: int,
                last_node_sequence_id: int | None = None) -> str | None:
    """Why `plan` (released to `base_end`) cannot continue `track`'s order; None if it can.

    The base cannot be taken back (6.6.2): a plan continues the order when it drives
    the released nodes from where it starts (a released node, or a lead point on a
    released edge: at or behind the robot's last node, or up to `AHEAD_M` ahead of it)
    to the decision point unchanged, with the same actions on the nodes ahead of the
    robot (`last_node_sequence_id`, from its state), and waits nowhere before it.
    """
    found = _align(track, plan, base_end, last_node_sequence_id)
    return found if isinstance(found, str) else None


def stitch(track: OrderTrack, plan: Plan, base_end: int, header: HeaderFields,
           settings: OrderSettings, drops: Collection[str] = (),
           last_node_sequence_id: int | None = None) -> tuple[Order, OrderTrack]:
    """The order update that releases `plan` up to waypoint `base_end`.

    `plan` is the plan `track` follows (the base grows as holds are granted) or a new
    revision of it that keeps the base; the update's first node is the previous
    decision point as first sent, then the new nodes with their sequenceIds running on
    (6.6.2). Raises `BaseChanged` when `base_change` gives a reason.
    """
    found = _align(track, plan, base_end, last_node_sequence_id)
    if isinstance(found, str):
        raise BaseChanged(track.order_id, found)
    if track.order_update_id >= UINT32_MAX:
        raise BaseChanged(track.order_id, "orderUpdateId is exhausted")
    stops, anchor = found.stops, found.anchor
    seq0 = track.nodes[anchor].sequenceId
    k_dec = track.decision - anchor
    b = max(k_dec, min(stop_of(stops, base_end), k_dec + settings.max_release_nodes))
    end = min(len(stops), b + 1 + settings.max_horizon_nodes)
    new = tuple(_node(stops[k], seq0 + 2 * k, k <= b, settings, drops, False)
                for k in range(k_dec + 1, end))
    edges = [_edge(stops[k - 1], stops[k], seq0 + 2 * k - 1, k <= b)
             for k in range(k_dec + 1, end)]
    update = track.order_update_id + 1
    order = Order(**header.fields(), orderId=track.order_id, orderUpdateId=update,
                  nodes=[track.decision_node, *new], edges=edges)
    nodes = track.nodes[anchor:track.decision + 1] + new
    return order, OrderTrack(track.order_id, update, plan.plan_id, plan.revision, stops,
                             nodes, b)


def replace_order(track: OrderTrack, plan: Plan, base_end: int, order_header: HeaderFields,
                  instant_header: HeaderFields, settings: OrderSettings,
                  drops: Collection[str] = ()) -> tuple[InstantActions, Order, OrderTrack]:
    """cancelOrder for `track`'s order, then a new order for `plan` (6.6.3)."""
    cancel = cancel_order(instant_header)
    order, new_track = new_order(plan, base_end, order_header, settings, drops)
    if new_track.order_id == track.order_id:
        raise PlanNotMappable(f"plan {plan.plan_id!r} rev {plan.revision} would reuse orderId "
                              f"{track.order_id!r}; a replacement needs a new revision")
    return cancel, order, new_track


__all__ = [
    "ACTION_ID_SEPARATOR", "DROP", "OPTIONAL_FIELDS", "PICK", "OrderSettings", "OrderTrack",
    "Stop", "action_id",
    "base_change", "edge_id", "granted_base_end", "new_order", "node_id", "order_id_for",
    "removed_work", "replace_order", "route", "stitch", "stop_of", "task_of_action",
]
