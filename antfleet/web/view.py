"""Fold bus messages into the dashboard's view model (pure: no bus, no clock, no I/O).

Everything here comes from the bus and is untrusted: payloads are decoded with the
schemas' size-checked `from_bytes`, a robot's identity is taken from its key, and every
collection is bounded (robots, orders, events, path points). A payload that does not
decode, or disagrees with its key, is counted in `dropped` and changes nothing else.

Each change takes the next value of one sequence counter, so a page that has seen
everything up to `seq` asks for `changes(seq)` and gets only what moved since.
"""

from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass, field
from typing import Any

from antfleet.web.orders import is_late, next_task, order_row
from antfleet.web.paths import DrivenPath, PathSums
from schemas.config import Footprint, PlannerConfig
from schemas.errors import SchemaError
from schemas.fleet import FleetClock, FleetStatus, MapMessage
from schemas.keys import parse_key
from schemas.orders import OrderStatus
from schemas.robot import EventKind, Plan, PlanTask, RobotEvent, RobotState

MAX_ROBOTS = 1000  # as many as a fleet/status may list
MAX_ORDERS = 2000  # the dispatcher's max_open_orders; final ones are evicted first
MAX_EVENTS = 200
MAX_PATH_POINTS = 1500  # per plan, after dropping the hold waypoints' repeats
MAX_HOLDS = 200  # per plan
MAX_JUMP_M = 5.0  # a pose step longer than this is a restart, not distance driven
# f1-f4 are worked out again once this many states per robot came in (about once a
# second at the contract's 10 Hz), not for every frame a page asks for.
METRICS_EVERY_STATES = 10


@dataclass
class RobotView:
    robot_id: str
    footprint: Footprint
    alive: bool = False
    state: RobotState | None = None
    plan: Plan | None = None
    distance_m: float = 0.0
    path: DrivenPath | None = None
    seq: int = 0
    plan_seq: int = 0


@dataclass
class OrderView:
    row: dict[str, Any]
    late: bool = False
    seq: int = 0


@dataclass
class Kpis:
    plans: int = 0
    replans_requested: int = 0
    conflicts: int = 0
    plan_rejections: int = 0
    faults: int = 0
    first_accepted: float | None = None  # the run start for f2, as the analysis takes it
    last_done: float | None = None  # fleet time of the latest task_done
    states_since: int = 0  # states folded since f1-f4 were last worked out
    paths: PathSums | None = None


@dataclass
class FleetView:
    """What the dashboard shows, folded from bus messages of one fleet."""

    fleet: str
    footprints: dict[str, Footprint] = field(default_factory=dict)
    default_footprint: Footprint = field(default_factory=Footprint)
    turn_threshold: float = PlannerConfig().turn_threshold_rad  # f3's, from the config
    seq: int = 0
    robots: dict[str, RobotView] = field(default_factory=dict)
    orders: dict[str, OrderView] = field(default_factory=dict)
    events: deque[dict[str, Any]] = field(default_factory=lambda: deque(maxlen=MAX_EVENTS))
    kpis: Kpis = field(default_factory=Kpis)
    status: FleetStatus | None = None
    map_json: bytes | None = None
    map_seq: int = 0
    dispatcher_alive: bool = False
    dropped: Counter[str] = field(default_factory=Counter)

    def _next(self) -> int:
        self.seq += 1
        return self.seq

    @property
    def clock(self) -> FleetClock | None:
        return self.status.clock if self.status is not None else None

    # -- folding ------------------------------------------------------------------------

    def apply(self, key: str, payload: bytes) -> bool:
        """Fold one put on `key`; False (and counted in `dropped`) if it was not taken."""
        parsed = parse_key(key)
        if parsed is None or parsed.fleet != self.fleet:
            return self._drop("foreign_key")
        try:
            return self._apply(parsed.kind, parsed.entity, payload)
        except SchemaError:
            return self._drop(parsed.kind)

    def _apply(self, kind: str, entity: str | None, payload: bytes) -> bool:
        if kind == "robot_state":
            return self._state(entity, RobotState.from_bytes(payload))
        if kind == "robot_plan":
            return self._plan(entity, Plan.from_bytes(payload))
        if kind == "robot_events":
            return self._event(entity, RobotEvent.from_bytes(payload))
        if kind == "order_status":
            return self._order(entity, OrderStatus.from_bytes(payload))
        if kind == "fleet_status":
            return self._status(FleetStatus.from_bytes(payload))
        if kind == "map":
            return self._map(MapMessage.from_bytes(payload))
        return False  # queries' keys and tokens carry nothing to show

    def apply_token(self, key: str, alive: bool) -> bool:
        """A liveliness token of a robot or the dispatcher appeared (or went)."""
        parsed = parse_key(key)
        if parsed is None or parsed.fleet != self.fleet:
            return self._drop("foreign_key")
        if parsed.kind == "dispatcher_alive":
            self.dispatcher_alive = alive
            self._note("dispatcher", "up" if alive else "lost")
            return True
        if parsed.kind == "robot_alive" and parsed.entity:
            robot = self._robot(parsed.entity)
            if robot is None:
                return False
            robot.alive, robot.seq = alive, self._next()
            self._note(parsed.entity, "alive" if alive else "lost")
            return True
        return False

    def _drop(self, what: str) -> bool:
        self.dropped[what] += 1
        return False

    def _robot(self, robot_id: str) -> RobotView | None:
        robot = self.robots.get(robot_id)
        if robot is None:
            if len(self.robots) >= MAX_ROBOTS:
                self._drop("too_many_robots")
                return None
            fp = self.footprints.get(robot_id, self.default_footprint)
            robot = self.robots[robot_id] = RobotView(robot_id, fp)
        return robot

    def _state(self, entity: str | None, st: RobotState) -> bool:
        if entity != st.robot_id:
            return self._drop("robot_state")  # identity comes from the key
        robot = self._robot(st.robot_id)
        if robot is None:
            return False
        old = robot.state
        if old is not None and st.stamp < old.stamp:
            return False  # an older state overtaken by a newer one
        if old is not None:
            step = math.hypot(st.pose.x - old.pose.x, st.pose.y - old.pose.y)
            robot.distance_m += step if step <= MAX_JUMP_M else 0.0
        if robot.path is None:
            robot.path = DrivenPath(self.turn_threshold)
        robot.path.add(st.pose.x, st.pose.y)
        self.kpis.states_since += 1
        robot.state, robot.alive, robot.seq = st, True, self._next()
        return True

    def _plan(self, entity: str | None, plan: Plan) -> bool:
        if entity != plan.robot_id:
            return self._drop("robot_plan")
        robot = self._robot(plan.robot_id)
        if robot is None:
            return False
        robot.plan, robot.plan_seq = plan, self._next()
        self.kpis.plans += 1
        return True

    def _event(self, entity: str | None, ev: RobotEvent) -> bool:
        if entity != ev.robot_id:
            return self._drop("robot_events")
        k = self.kpis
        if ev.kind == EventKind.REPLAN_REQUESTED:
            k.replans_requested += 1
        elif ev.kind == EventKind.CONFLICT_DETECTED:
            k.conflicts += 1
        elif ev.kind == EventKind.PLAN_REJECTED:
            k.plan_rejections += 1
        elif ev.kind == EventKind.FAULT:
            k.faults += 1
        elif ev.kind == EventKind.TASK_DONE:
            k.last_done = ev.stamp if k.last_done is None else max(k.last_done, ev.stamp)
        what = ev.kind.value + "".join(f" {x}" for x in (ev.order_id, ev.task_id) if x)
        self._note(ev.robot_id, what, ev.reason, ev.stamp)
        return True

    def _order(self, entity: str | None, st: OrderStatus) -> bool:
        if entity != st.order_id:
            return self._drop("order_status")
        old = self.orders.get(st.order_id)
        row = order_row(st)
        if st.accepted_at is not None:
            k = self.kpis
            k.first_accepted = st.accepted_at if k.first_accepted is None else \
                min(k.first_accepted, st.accepted_at)
        if old is not None and old.row == row:
            return True  # a status put again (dispatcher restart): nothing moved
        if old is None and len(self.orders) >= MAX_ORDERS:
            self._evict()
        self.orders[st.order_id] = OrderView(row, seq=self._next())
        if old is None or old.row["state"] != row["state"]:
            self._note(st.order_id, row["state"], row["reason"], st.stamp)
        return True

    def _evict(self) -> None:
        """Make room: the final order updated longest ago goes (else the oldest at all)."""
        finals = [(v.seq, oid) for oid, v in self.orders.items() if v.row["final"]]
        pool = finals or [(v.seq, oid) for oid, v in self.orders.items()]
        del self.orders[min(pool)[1]]

    def _status(self, st: FleetStatus) -> bool:
        if st.fleet != self.fleet:
            return self._drop("fleet_status")
        self.status = st
        for summary in st.robots:
            robot = self._robot(summary.robot_id)
            if robot is not None and robot.alive != summary.alive:
                robot.alive, robot.seq = summary.alive, self._next()
        for o in st.open_orders:  # orders accepted before this server started listening
            if o.order_id not in self.orders and len(self.orders) < MAX_ORDERS:
                row = {"order_id": o.order_id, "state": o.state.value, "final": False,
                       "owner": None, "accepted_at": o.accepted_at, "code": None,
                       "reason": None, "robots": list(o.robots), "eta": o.eta, "due": o.due,
                       "tasks": []}
                self.orders[o.order_id] = OrderView(row, seq=self._next())
        return True

    def _map(self, msg: MapMessage) -> bool:
        data = msg.to_bytes()
        if data != self.map_json:
            self.map_json, self.map_seq = data, self._next()
        return True

    def _note(self, who: str, what: str, reason: str | None = None,
              stamp: float | None = None) -> None:
        self.events.append({"seq": self._next(), "t": stamp, "who": who, "what": what,
                            "reason": (reason or "")[:200] or None})

    def advance(self, now: float) -> None:
        """Re-mark lateness at fleet time `now` (an open order turns late as time passes)."""
        for view in self.orders.values():
            late = is_late(view.row, now)
            if late != view.late:
                view.late, view.seq = late, self._next()

    # -- what the page gets -------------------------------------------------------------

    def changes(self, since: int, now: float | None) -> dict[str, Any]:
        """Everything that changed after `since`, plus the live figures; `seq` is the new
        cursor. Robots are always all sent (they move every frame)."""
        return {
            "seq": self.seq,
            "now": now,
            "fleet": self.fleet,
            "dispatcher_alive": self.dispatcher_alive,
            "map_seq": self.map_seq,
            "robots": [robot_frame(r) for r in self.robots.values()],
            "plans": [plan_frame(r) for r in self.robots.values()
                      if r.plan is not None and r.plan_seq > since],
            "orders": [{**v.row, "late": v.late} for v in self.orders.values() if v.seq > since],
            "events": [e for e in self.events if e["seq"] > since],
            "kpis": self.kpi_frame(),
        }

    def kpi_frame(self) -> dict[str, Any]:
        """Completion and on-time rates (the dispatcher's own counts when it has sent
        them), plans, replan requests, conflicts, deadlocks, distance driven (f1 so far)."""
        by_state: Counter[str] = Counter(v.row["state"] for v in self.orders.values())
        if self.status is not None and self.status.orders_by_state:
            by_state = Counter(self.status.orders_by_state)
        done, late, failed = by_state["completed"], by_state["late"], by_state["failed"]
        ended = done + late + failed
        return {
            "orders_by_state": dict(sorted(by_state.items())),
            "completion": (done + late) / ended if ended else None,
            "on_time": done / (done + late) if done + late else None,
            "plans": self.kpis.plans,
            "replans_requested": self.kpis.replans_requested,
            "conflicts": self.kpis.conflicts,
            "plan_rejections": self.kpis.plan_rejections,
            "faults": self.kpis.faults,
            "deadlocks_resolved": self.status.deadlocks_resolved if self.status else 0,
            "deadlocks_unresolved": self.status.deadlocks_unresolved if self.status else 0,
            "distance_m": round(sum(r.distance_m for r in self.robots.values()), 1),
            **self._paper_metrics(),
            "dropped": sum(self.dropped.values()),
        }

    def _paper_metrics(self) -> dict[str, Any]:
        """f1-f4 so far, as `antfleet analyze` works them out of a run file: f1, f3 and f4
        on each robot's simplified driven path (`paths.py`), f2 from the first accepted
        order to the latest task done."""
        k = self.kpis
        if k.paths is None or k.states_since >= METRICS_EVERY_STATES * max(1, len(self.robots)):
            total = PathSums()
            for r in self.robots.values():
                if r.path is not None:
                    total = total + r.path.sums()
            k.paths, k.states_since = total, 0
        f2 = None if k.last_done is None or k.first_accepted is None else \
            max(0.0, k.last_done - k.first_accepted)
        return {"f1_m": round(k.paths.length, 1), "f2_s": None if f2 is None else round(f2, 1),
                "f3_turns": k.paths.turns, "f4_rad": round(k.paths.f4, 2)}


def robot_frame(r: RobotView) -> dict[str, Any]:
    """One robot's pose, mode and what it does next, for the map and its detail panel."""
    st, fp = r.state, r.footprint
    out: dict[str, Any] = {
        "robot_id": r.robot_id, "alive": r.alive,
        "footprint": {"shape": fp.shape, "length": fp.length, "width": fp.width,
                      "radius": fp.radius},
        "distance_m": round(r.distance_m, 1), "battery": None,  # no battery in the contract
    }
    if st is None:
        return out
    out.update(x=st.pose.x, y=st.pose.y, theta=st.pose.theta, speed=st.speed,
               mode=st.mode.value, task_id=st.task_id, t=st.stamp,
               waypoint_index=st.waypoint_index, revision=st.revision)
    plan = r.plan
    on_plan = plan is not None and plan.plan_id == st.plan_id and plan.revision == st.revision
    out["on_plan"] = on_plan
    if plan is not None:
        nxt = next_task(plan.tasks, st.waypoint_index if on_plan else 0, st.task_id)
        out["next"] = _task_frame(plan, nxt) if nxt is not None else None
    return out


def _task_frame(plan: Plan, task: PlanTask) -> dict[str, Any]:
    wp = plan.waypoints[task.waypoint_index]
    return {"task_id": task.task_id, "order_id": task.order_id, "x": wp.x, "y": wp.y,
            "waypoint_index": task.waypoint_index, "latest": task.window.latest}


def plan_frame(r: RobotView) -> dict[str, Any]:
    """A plan's path as points with their waypoint indices (repeats of a hold dropped,
    thinned to MAX_PATH_POINTS), so the page can draw what is left of it."""
    assert r.plan is not None
    pts: list[tuple[float, float, int]] = []
    for i, w in enumerate(r.plan.waypoints):
        if not pts or (pts[-1][0], pts[-1][1]) != (w.x, w.y):
            pts.append((round(w.x, 3), round(w.y, 3), i))
    if len(pts) > MAX_PATH_POINTS:
        stride = math.ceil(len(pts) / MAX_PATH_POINTS)
        pts = pts[::stride] + [pts[-1]]
    return {"robot_id": r.robot_id, "plan_id": r.plan.plan_id, "revision": r.plan.revision,
            "points": pts, "holds": holds(r.plan),
            "tasks": [_task_frame(r.plan, t) for t in r.plan.tasks]}


def holds(plan: Plan) -> list[dict[str, Any]]:
    """Where the plan keeps the robot in place, and from when until when (fleet s): the
    holds it reserves at stations and where it waits for others, at most MAX_HOLDS."""
    out: list[dict[str, Any]] = []
    wps, i = plan.waypoints, 0
    while i < len(wps) and len(out) < MAX_HOLDS:
        j = i
        while j + 1 < len(wps) and (wps[j + 1].x, wps[j + 1].y) == (wps[i].x, wps[i].y):
            j += 1
        if wps[j].t > wps[i].t:
            out.append({"x": wps[i].x, "y": wps[i].y, "from": wps[i].t, "until": wps[j].t,
                        "last_index": j})
        i = j + 1
    return out


__all__ = ["MAX_EVENTS", "MAX_ORDERS", "MAX_ROBOTS", "FleetView", "holds", "plan_frame",
           "robot_frame"]
