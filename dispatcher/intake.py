"""Order intake: decode and validate a submission, decide accept or reject (pure).

Checks, in order, each rejection naming the field and value:
schema and size (`malformed`, `too_large`), resubmission (`duplicate_id` when
the id is known with different content; the same content is accepted again with
`duplicate=True`), `capacity`, stations (`unknown_station`,
`unreachable_station`), windows (`window_past`) and feasibility
(`infeasible_window`: no robot can arrive before the window closes; the message
gives the earliest possible arrival). With `accept_at_risk` an infeasible task
is accepted and listed in `at_risk` instead.

Feasibility uses a lower bound on arrival — the robot's ready time plus one
rest-to-rest run over the roadmap's shortest distance (turns ignored; with shortcut
legs, that distance over the 8-connected lattice's stretch 1/cos(pi/8), since a
shortcut can cut a lattice staircase to its straight line) — from
distance tables built once per roadmap, so a reply takes well under a
millisecond. A task that passes may still turn out unservable once robots are
busy; the scheduler then reports it and the order fails when its window passes.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import networkx as nx

from planner.motion import run_time
from schemas.common import ID_MAX_LENGTH
from schemas.config import Kinematics
from schemas.errors import DecodeError, PayloadTooLarge, SchemaError
from schemas.keys import check_id
from schemas.orders import Order, RejectCode, TimeWindow


@dataclass(frozen=True)
class RobotAvailability:
    """Where a robot will be free and when (fleet seconds), for the feasibility bound."""

    robot_id: str
    node: int
    ready_at: float
    kinematics: Kinematics


# The most an 8-connected lattice path is longer than the straight line it follows. A
# shortcut run is at least the lattice distance of its ends over this wherever the
# lattice beside it is free: nearly everywhere on a warehouse map, but not a proof.
LATTICE_STRETCH = 1.0 / math.cos(math.pi / 8)


class TravelTable:
    """Shortest roadmap distances from every station to every node (built once).

    `any_angle`: legs are shortcut (`[roadmap] smoothing`), so a robot may drive less
    than the lattice distance; the bound divides it by LATTICE_STRETCH."""

    def __init__(self, graph: nx.Graph, stations: Mapping[str, int],
                 any_angle: bool = False) -> None:
        self.stations = dict(stations)
        self.scale = 1.0 / LATTICE_STRETCH if any_angle else 1.0
        self._dist: dict[str, dict[int, float]] = {
            name: nx.single_source_dijkstra_path_length(graph, node, weight="length")
            for name, node in self.stations.items()
        }

    def distance(self, station: str, node: int) -> float:
        """Metres from `node` to `station` over the roadmap; inf when unreachable."""
        return self._dist[station].get(node, math.inf)

    def reachable(self, station: str, nodes: Sequence[int]) -> bool:
        d = self._dist[station]
        return any(n in d for n in nodes)

    def earliest_arrival(self, station: str, robots: Sequence[RobotAvailability]
                         ) -> tuple[float, str | None]:
        """(lower bound on the arrival time, robot achieving it) over `robots`."""
        best, who = math.inf, None
        for r in robots:
            d = self.distance(station, r.node)
            if math.isfinite(d):
                if self.scale != 1.0:
                    d *= self.scale
                t = r.ready_at + run_time(d, r.kinematics)
                if t < best:
                    best, who = t, r.robot_id
        return best, who


@dataclass(frozen=True)
class KnownOrder:
    content_key: str  # the order's canonical content, or its digest once archived
    accepted_at: float
    at_risk: tuple[str, ...] = ()

    def same_content(self, order: Order) -> bool:
        key = order.content_key()
        return self.content_key in (key, content_digest(key))


def content_digest(content_key: str) -> str:
    """A short stand-in for an archived order's content (resubmissions compare to it)."""
    return "sha256:" + hashlib.sha256(content_key.encode()).hexdigest()[:32]


@dataclass(frozen=True)
class IntakeContext:
    """What intake needs to know about the dispatcher's state at `now`."""

    now: float
    travel: TravelTable
    robots: Sequence[RobotAvailability]
    known: Callable[[str], KnownOrder | None]
    open_orders: int
    max_open_orders: int
    accept_at_risk: bool = False
    open_tasks: int = 0
    max_open_tasks: int = 1_000_000


@dataclass(frozen=True)
class Accepted:
    order: Order
    windows: dict[str, TimeWindow]
    """Absolute window of each task, by task id."""
    accepted_at: float
    at_risk: tuple[str, ...] = ()
    duplicate: bool = False


@dataclass(frozen=True)
class Rejected:
    code: RejectCode
    message: str
    order_id: str | None = None


IntakeResult = Accepted | Rejected


MAX_FLEET_TIME = 1e9  # FleetSeconds' upper bound: a window shifted past it cannot exist


def guess_order_id(raw: bytes) -> str | None:
    """The order id of an undecodable payload when it still names a valid one."""
    if len(raw) > 256 * 1024:
        return None
    try:
        doc = json.loads(raw)
    except (ValueError, UnicodeDecodeError, RecursionError):
        return None
    oid = doc.get("order_id") if isinstance(doc, dict) else None
    if not isinstance(oid, str) or len(oid) > ID_MAX_LENGTH:
        return None
    try:
        return check_id(oid)
    except SchemaError:
        return None


def review(raw: bytes, ctx: IntakeContext) -> IntakeResult:
    """Accept or reject one submission."""
    try:
        order = Order.from_bytes(raw)
    except PayloadTooLarge as exc:
        return Rejected(RejectCode.TOO_LARGE, str(exc))
    except DecodeError as exc:
        return Rejected(RejectCode.MALFORMED, str(exc), guess_order_id(raw))
    oid = order.order_id

    known = ctx.known(oid)
    if known is not None:
        if known.same_content(order):
            return Accepted(order, {}, known.accepted_at, known.at_risk, duplicate=True)
        return Rejected(RejectCode.DUPLICATE_ID,
                        f"order_id {oid!r} was already accepted with different content", oid)
    if ctx.open_orders >= ctx.max_open_orders:
        return Rejected(RejectCode.CAPACITY,
                        f"{ctx.open_orders} orders are open (limit {ctx.max_open_orders})", oid)
    if ctx.open_tasks + len(order.tasks) > ctx.max_open_tasks:
        return Rejected(RejectCode.CAPACITY,
                        f"{ctx.open_tasks} tasks are open and the order brings "
                        f"{len(order.tasks)} (limit {ctx.max_open_tasks})", oid)

    nodes = [r.node for r in ctx.robots]
    for i, task in enumerate(order.tasks):
        if task.station not in ctx.travel.stations:
            return Rejected(RejectCode.UNKNOWN_STATION,
                            f"tasks.{i}.station: {task.station!r} is not a station of the map",
                            oid)
        if not ctx.travel.reachable(task.station, nodes):
            return Rejected(RejectCode.UNREACHABLE_STATION,
                            f"tasks.{i}.station: {task.station!r} cannot be reached by any "
                            f"available robot", oid)

    offset = 0.0 if order.absolute_time else ctx.now
    windows: dict[str, TimeWindow] = {}
    at_risk: list[str] = []
    for i, task in enumerate(order.tasks):
        if task.window.latest + offset > MAX_FLEET_TIME:
            return Rejected(RejectCode.MALFORMED,
                            f"tasks.{i}.window: latest {task.window.latest:g} after acceptance "
                            f"is past the fleet-time limit ({MAX_FLEET_TIME:g} s)", oid)
        w = task.window.shifted(offset)
        if w.latest < ctx.now:
            return Rejected(RejectCode.WINDOW_PAST,
                            f"tasks.{i}.window: latest {w.latest:.3f} is already past "
                            f"(fleet time {ctx.now:.3f})", oid)
        windows[task.task_id] = w
        arrival, robot = ctx.travel.earliest_arrival(task.station, ctx.robots)
        if arrival > w.latest:
            if not ctx.accept_at_risk:
                return Rejected(
                    RejectCode.INFEASIBLE_WINDOW,
                    f"tasks.{i}.window: no robot can reach {task.station!r} by latest "
                    f"{_as_given(w.latest, offset, order.absolute_time)}; the earliest "
                    f"arrival is {_as_given(arrival, offset, order.absolute_time)} "
                    f"(robot {robot})", oid)
            at_risk.append(task.task_id)
    return Accepted(order, windows, ctx.now, tuple(at_risk))


def _as_given(t: float, offset: float, absolute: bool) -> str:
    """A fleet time in the order's own terms: relative windows read relative."""
    if absolute:
        return f"{t:.3f} (fleet time)"
    return f"{t - offset:.1f} s after acceptance"


__all__ = [
    "Accepted", "IntakeContext", "IntakeResult", "KnownOrder", "Rejected", "RobotAvailability",
    "TravelTable", "content_digest", "guess_order_id", "review",
]
