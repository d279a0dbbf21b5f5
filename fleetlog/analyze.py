"""KPIs of a recorded run: the paper's metrics per robot and for the fleet, read back from MCAP.

The geometric metrics (f1 length, f3 turns, turning, f4, curvature std) and the
task metrics (f2 makespan, completion %) come from `planner.metrics`, applied to
the trajectories the robots reported (`robots/*/state`, ordered by stamp) and to
the task outcomes the dispatcher reported (`orders/*/status`, with the agents'
`task_arrived`/`task_done` events filling in missing times). Nothing here is a
second implementation of a metric.

Definitions (fleet seconds throughout):
- run start = the first `accepted` order status (else the first robot state); f2 is
  measured from it.
- a task is completed (served) when it has a done time; a completed task is on time
  when it arrived by its window's `latest` (hard windows, sec. II.A), else late; every
  other task is unserved, also one reached but not done by the end of the log. So
  on time + late = completed and completed + unserved = tasks (`TaskRow.outcome` is
  the one definition). Tasks of rejected orders and cancelled tasks are not counted.
- an order is on time when the dispatcher's last status says `completed`; the others
  (rejected ones aside) are counted by their outcome code (`OrderStatus.code`, `none`
  when absent). A refused resubmission republishes the order's status with the
  refusal's RejectCode: that code is not the order's outcome and is skipped.
- order latency: accepted -> planned and accepted -> done (first completed/late
  status), from the stamps of the order's status transitions; `accepted_at` of the
  statuses stands in when the `accepted` status itself was not recorded.
- replans: plans a robot received beyond its first (distinct plan_id/revision).
- conflicts: `conflict_detected` events; replan requests: `replan_requested` events.
- trajectories are reduced to turning points first (`simplify`, 1 cm), see SIMPLIFY_TOL_M.
- clearance: the smallest footprint-to-footprint distance (python-fcl, footprints
  from the recorded fleet config, default `Footprint()`) over every pair of robots,
  at common times spaced by the median state period, poses interpolated linearly.
"""

from __future__ import annotations

import json
import math
import os
from collections import Counter, defaultdict
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from pydantic import ValidationError
from pydantic_core import from_json

from fleetlog.errors import AnalysisError
from fleetlog.reader import RunInfo, RunReader, TopicTally
from planner.footprint import footprint_object, objects_distance
from planner.metrics import TaskOutcome, dedupe, fleet_metrics
from schemas.config import FleetConfig, Footprint, PlannerConfig
from schemas.fleet import MapMessage
from schemas.keys import parse_key
from schemas.orders import OrderState, OrderStatus, RejectCode, TaskState
from schemas.robot import EventKind, Plan, RobotEvent

NO_CODE = "none"  # the outcome-code count's key for an order whose status gave no code
MAX_GAP_S = 2.0  # fleet s; no clearance is computed across a longer hole in a robot's states
SIMPLIFY_TOL_M = 0.01
"""Driven trajectories are reduced to their turning points (Ramer-Douglas-Peucker with
point-to-segment distance, 1 cm) before the metrics: at 10 Hz a robot braking into a
corner leaves sub-millimetre steps whose headings are noise, and the discrete curvature
(angle / step length) of those steps dominated curvature std on real runs (8000 rad/m).
The paper computes its metrics on waypoint polylines; this is their analogue."""


@dataclass
class Trajectory:
    """A robot's reported poses, sorted by stamp (fleet seconds)."""

    robot_id: str
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    speed: np.ndarray

    @property
    def xy(self) -> np.ndarray:
        return np.stack([self.x, self.y], axis=1)


@dataclass
class RunData:
    """What analysis needs from a run, decoded in one pass."""

    info: RunInfo
    config: FleetConfig | None
    map: MapMessage | None
    trajectories: dict[str, Trajectory]
    statuses: dict[str, list[OrderStatus]]
    plans: dict[str, list[Plan]]
    events: list[RobotEvent]
    invalid: int = 0


def load_run(path: str | os.PathLike[str]) -> RunData:
    """Read a run once: robot states as arrays (JSON, unvalidated: the hot path), the
    rarer order statuses, plans, events and the map as validated models."""
    tally = TopicTally()
    rows: dict[str, list[tuple[float, float, float, float, float]]] = defaultdict(list)
    statuses: dict[str, list[OrderStatus]] = defaultdict(list)
    plans: dict[str, list[Plan]] = defaultdict(list)
    events: list[RobotEvent] = []
    map_msg: MapMessage | None = None
    invalid = 0
    kinds: dict[str, str] = {}  # topic -> key kind ("" outside the contract), parsed once
    with RunReader(path) as reader:
        for e in reader.entries(log_time_order=False):  # sorted by stamp below
            tally.add(e)
            kind = kinds.get(e.topic)
            if kind is None:
                parsed = parse_key(e.topic)
                kind = kinds[e.topic] = parsed.kind if parsed else ""
            if not kind or e.is_raw:
                continue
            try:
                if kind == "robot_state":
                    s = from_json(e.data)  # pydantic-core's parser: ~2x json.loads
                    p = s["pose"]
                    rows[s["robot_id"]].append((float(s.get("stamp", e.fleet_time)),
                                                float(p["x"]), float(p["y"]),
                                                float(p.get("theta", 0.0)),
                                                float(s.get("speed", 0.0))))
                elif kind == "order_status":
                    st = OrderStatus.model_validate_json(e.data)
                    statuses[st.order_id].append(st)
                elif kind == "robot_plan":
                    plan = Plan.model_validate_json(e.data)
                    plans[plan.robot_id].append(plan)
                elif kind == "robot_events":
                    events.append(RobotEvent.model_validate_json(e.data))
                elif kind == "map":
                    map_msg = MapMessage.model_validate_json(e.data)
            except (ValidationError, ValueError, KeyError, TypeError):
                invalid += 1  # a malformed message is counted, not fatal
        info = reader.info_from(tally)
    trajectories = {}
    for rid, r in rows.items():
        a = np.asarray(r, dtype=float)
        a = a[np.argsort(a[:, 0], kind="stable")]
        trajectories[rid] = Trajectory(rid, a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4])
    for sts in statuses.values():
        sts.sort(key=lambda s: s.stamp)
    events.sort(key=lambda ev: ev.stamp)
    return RunData(info=info, config=_config(info.metadata), map=map_msg,
                   trajectories=trajectories, statuses=dict(statuses), plans=dict(plans),
                   events=events, invalid=invalid)


def _config(meta: Mapping[str, Mapping[str, str]]) -> FleetConfig | None:
    text = meta.get("antfleet", {}).get("config", "")
    if not text:
        return None
    try:
        return FleetConfig.model_validate_json(text)
    except ValidationError:
        return None


# -- results -------------------------------------------------------------------------------


@dataclass(frozen=True)
class TaskRow:
    """One task's times and outcome; `code`/`reason` as the dispatcher's last status gave
    them (None when absent). The flags are derived from `outcome`, never passed in."""

    order_id: str
    task_id: str
    robot_id: str | None
    station: str
    earliest: float
    latest: float
    state: str
    arrival: float | None
    done: float | None
    on_time: bool = field(init=False)
    late: bool = field(init=False)
    served: bool = field(init=False)  # completed: its service is done
    code: str | None = None
    reason: str | None = None

    def __post_init__(self) -> None:
        o = self.outcome
        object.__setattr__(self, "on_time", o.on_time)
        object.__setattr__(self, "late", o.served and not o.on_time)
        object.__setattr__(self, "served", o.served)

    @property
    def outcome(self) -> TaskOutcome:
        """The one definition of a task's outcome, behind both these flags and the counts.

        Only a done task is served: `planner.metrics` counts an arrival alone as served and
        on time, which counted a task reached but never finished (in service when the log
        ended, or its robot lost) as on time but not completed."""
        return TaskOutcome(f"{self.order_id}/{self.task_id}", self.earliest, self.latest,
                           self.arrival if self.done is not None else None, self.done)


@dataclass(frozen=True)
class OrderRow:
    order_id: str
    final_state: str
    accepted_at: float | None
    planned_at: float | None
    done_at: float | None
    code: str | None = None  # outcome code of the order's last status (RejectCode if rejected)
    reason: str | None = None

    @property
    def counted(self) -> bool:
        """Accepted at some point: a rejected order has no tasks or outcome to count."""
        return self.final_state != OrderState.REJECTED

    @property
    def on_time(self) -> bool:
        return self.final_state == OrderState.COMPLETED

    @property
    def to_planned(self) -> float | None:
        if self.accepted_at is None or self.planned_at is None:
            return None
        return self.planned_at - self.accepted_at

    @property
    def to_done(self) -> float | None:
        if self.accepted_at is None or self.done_at is None:
            return None
        return self.done_at - self.accepted_at


@dataclass(frozen=True)
class Stats:
    count: int
    mean: float | None
    p50: float | None
    p95: float | None
    max: float | None

    @staticmethod
    def of(values: Iterable[float | None]) -> Stats:
        v = np.asarray([x for x in values if x is not None], dtype=float)
        if not len(v):
            return Stats(0, None, None, None, None)
        return Stats(len(v), float(v.mean()), float(np.percentile(v, 50)),
                     float(np.percentile(v, 95)), float(v.max()))


@dataclass(frozen=True)
class Clearance:
    """Smallest footprint separation seen (m) and when; 0 with `overlap` when footprints
    intersected (fcl reports no depth, so overlaps are not ranked)."""

    distance: float
    t: float
    robots: tuple[str, str]
    overlap: bool = False


@dataclass(frozen=True)
class Kpis:
    """The paper's metrics plus operations counters, for one robot or the whole fleet."""

    distance_m: float  # f1
    makespan_s: float  # f2, from the run start
    turns: int  # f3
    turning_rad: float
    mean_turn_rad: float
    f4_rad: float
    curvature_std: float
    tasks: int
    completed: int
    on_time: int
    late: int
    unserved: int
    completion_pct: float
    plans: int
    replans: int
    conflicts: int
    replan_requests: int
    states: int
    mean_speed: float
    max_speed: float


@dataclass(frozen=True)
class Analysis:
    info: RunInfo
    start: float
    turn_threshold_rad: float
    fleet: Kpis
    robots: dict[str, Kpis]
    tasks: list[TaskRow]
    orders: list[OrderRow]
    latency_to_planned: Stats
    latency_to_done: Stats
    clearance: Clearance | None
    invalid_messages: int = 0
    notes: list[str] = field(default_factory=list)
    # Counted orders not completed on time, by outcome code (NO_CODE when absent).
    not_on_time_by_code: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Everything, JSON-ready."""
        d = asdict(self)
        d["info"]["topics"] = [asdict(t) for t in self.info.topics.values()]
        d["info"]["duration_s"] = self.info.duration_s
        d["orders"] = [_order_dict(o) for o in self.orders]
        return d


def _order_dict(o: OrderRow) -> dict[str, Any]:
    """An order row with its derived columns, as JSON and orders.csv carry it."""
    return {**asdict(o), "on_time": o.on_time, "to_planned": o.to_planned,
            "to_done": o.to_done}


# -- analysis -------------------------------------------------------------------------------


def analyze(run: RunData) -> Analysis:
    """Compute every KPI of a decoded run."""
    cfg = run.config
    threshold = (cfg.planner if cfg else PlannerConfig()).turn_threshold_rad
    footprints = {r.robot_id: r.footprint for r in cfg.robots} if cfg else {}
    tasks = _task_rows(run)
    orders = _order_rows(run)
    accepted = [o.accepted_at for o in orders if o.accepted_at is not None]
    firsts = [float(tr.t[0]) for tr in run.trajectories.values() if len(tr.t)]
    start = min(accepted) if accepted else (min(firsts) if firsts else 0.0)

    robot_ids = sorted(set(run.trajectories) | {t.robot_id for t in tasks if t.robot_id}
                       | set(run.plans))
    robots = {}
    for rid in robot_ids:
        tr = run.trajectories.get(rid)
        robots[rid] = _kpis(
            [tr] if tr is not None else [], [t for t in tasks if t.robot_id == rid],
            {rid: run.plans.get(rid, [])}, [e for e in run.events if e.robot_id == rid],
            threshold, start)
    fleet = _kpis(list(run.trajectories.values()), tasks, run.plans, run.events, threshold, start)
    notes = []
    if not run.trajectories:
        notes.append("no robot states in the log: distances and clearance are empty")
    return Analysis(
        info=run.info, start=start, turn_threshold_rad=threshold, fleet=fleet, robots=robots,
        tasks=tasks, orders=orders,
        latency_to_planned=Stats.of(o.to_planned for o in orders),
        latency_to_done=Stats.of(o.to_done for o in orders),
        clearance=min_clearance(run.trajectories, footprints),
        invalid_messages=run.invalid, notes=notes,
        not_on_time_by_code=dict(Counter(o.code or NO_CODE for o in orders
                                         if o.counted and not o.on_time).most_common()),
    )


def analyze_file(path: str | os.PathLike[str]) -> Analysis:
    return analyze(load_run(path))


def simplify(xy: np.ndarray, tol: float = SIMPLIFY_TOL_M) -> np.ndarray:
    """The polyline's turning points, by Ramer-Douglas-Peucker with two tests per chord.

    A stretch is replaced by its chord only if every point is within `tol` of the chord
    segment AND the driven length exceeds the chord by at most `tol`; the second test
    keeps a robot that reverses along a line (its reversal lies on the chord). Such a
    stretch is split at the reversal's tip.
    """
    pts = dedupe(xy)
    n = len(pts)
    if n < 3:
        return pts
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    keep = np.zeros(n, dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, n - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        a, d = pts[i], pts[j] - pts[i]
        rel = pts[i + 1:j] - a
        dd = float(d @ d)
        u = np.clip(rel @ d / dd, 0.0, 1.0) if dd > 0 else np.zeros(len(rel))
        dist = np.hypot(rel[:, 0] - u * d[0], rel[:, 1] - u * d[1])
        k = int(np.argmax(dist))
        if dist[k] <= tol:
            if arc[j] - arc[i] - math.sqrt(dd) <= tol:
                continue
            # Driven farther than the chord while staying on it: a reversal inside the
            # chord's extent. Split at the tip: where progress along the chord first
            # falls back by more than `tol` from its running maximum.
            along = rel @ d / math.sqrt(dd) if dd > 0 else np.hypot(rel[:, 0], rel[:, 1])
            back = np.flatnonzero(np.maximum.accumulate(along) - along > tol)
            if not len(back):
                continue
            k = int(np.argmax(along[:back[0]])) if back[0] > 0 else 0
        m = i + 1 + k
        keep[m] = True
        stack += [(i, m), (m, j)]
    return pts[keep]


def _kpis(trajs: list[Trajectory], tasks: list[TaskRow], plans: Mapping[str, list[Plan]],
          events: list[RobotEvent], threshold: float, start: float) -> Kpis:
    fm = fleet_metrics([simplify(tr.xy) for tr in trajs], [t.outcome for t in tasks],
                       threshold, start)
    speeds = np.concatenate([tr.speed for tr in trajs]) if trajs else np.zeros(0)
    n_plans = replans = 0
    for ps in plans.values():
        distinct = len({(p.plan_id, p.revision) for p in ps})
        n_plans += distinct
        replans += max(0, distinct - 1)
    return Kpis(
        distance_m=fm.length, makespan_s=fm.makespan, turns=fm.turns,
        turning_rad=fm.turning_rad, mean_turn_rad=fm.mean_turn_rad, f4_rad=fm.f4,
        curvature_std=fm.curvature_std,
        tasks=fm.tasks, completed=fm.served, on_time=fm.on_time, late=fm.served - fm.on_time,
        unserved=fm.tasks - fm.served,
        completion_pct=fm.completion_pct, plans=n_plans, replans=replans,
        conflicts=sum(e.kind == EventKind.CONFLICT_DETECTED for e in events),
        replan_requests=sum(e.kind == EventKind.REPLAN_REQUESTED for e in events),
        states=int(sum(len(tr.t) for tr in trajs)),
        mean_speed=float(speeds.mean()) if len(speeds) else 0.0,
        max_speed=float(speeds.max()) if len(speeds) else 0.0,
    )


def _task_rows(run: RunData) -> list[TaskRow]:
    # Event times per task and robot, first report kept (events are sorted by stamp, and a
    # task can be reported twice): a robot that reached a task and was then lost must not
    # lend its arrival to the robot that served the task after it.
    arrived: dict[tuple[str, str], dict[str, float]] = defaultdict(dict)
    done: dict[tuple[str, str], dict[str, float]] = defaultdict(dict)
    for ev in run.events:
        if ev.order_id is None or ev.task_id is None:
            continue
        if ev.kind == EventKind.TASK_ARRIVED:
            arrived[(ev.order_id, ev.task_id)].setdefault(ev.robot_id, ev.stamp)
        elif ev.kind == EventKind.TASK_DONE:
            done[(ev.order_id, ev.task_id)].setdefault(ev.robot_id, ev.stamp)
    rows = []
    for oid, sts in sorted(run.statuses.items()):
        last = sts[-1]
        if last.state == OrderState.REJECTED:
            continue
        for ts in {t.task_id: t for t in last.tasks}.values():  # one row per task id
            if ts.state == TaskState.CANCELLED:
                continue
            a_by, d_by = arrived.get((oid, ts.task_id), {}), done.get((oid, ts.task_id), {})
            robot = ts.robot_id or next(iter(d_by), None) or next(iter(a_by), None)
            fin = ts.done_at if ts.done_at is not None else d_by.get(robot or "")
            arrival = ts.arrived_at if ts.arrived_at is not None else a_by.get(robot or "")
            if arrival is None:
                arrival = fin  # done implies it arrived; the arrival event may be missing
            rows.append(TaskRow(
                order_id=oid, task_id=ts.task_id, robot_id=robot, station=ts.station,
                earliest=ts.window.earliest, latest=ts.window.latest, state=ts.state.value,
                arrival=arrival, done=fin, code=ts.code.value if ts.code else None,
                reason=ts.reason))
    return rows


def _order_rows(run: RunData) -> list[OrderRow]:
    rows = []
    for oid, sts in sorted(run.statuses.items()):
        first: dict[OrderState, float] = {}
        for s in sts:
            first.setdefault(s.state, s.stamp)
        done = [first[s] for s in (OrderState.COMPLETED, OrderState.LATE) if s in first]
        accepted = next((s.accepted_at for s in sts if s.accepted_at is not None),
                        first.get(OrderState.ACCEPTED))
        # The last status speaking for the order itself (see the module docstring).
        told = next((s for s in reversed(sts) if s.state == OrderState.REJECTED
                     or not isinstance(s.code, RejectCode)), None)
        rows.append(OrderRow(order_id=oid, final_state=sts[-1].state.value,
                             accepted_at=accepted, planned_at=first.get(OrderState.PLANNED),
                             done_at=min(done) if done else None,
                             code=told.code.value if told and told.code else None,
                             reason=told.reason if told else None))
    return rows


# -- clearance ------------------------------------------------------------------------------


def _sample(tr: Trajectory, grid: np.ndarray) -> tuple[np.ndarray, ...]:
    """Poses at `grid` (linear interpolation; heading unwrapped) and a validity mask."""
    x = np.interp(grid, tr.t, tr.x)
    y = np.interp(grid, tr.t, tr.y)
    th = np.interp(grid, tr.t, np.unwrap(tr.theta))
    i = np.clip(np.searchsorted(tr.t, grid), 1, len(tr.t) - 1)
    gap = tr.t[i] - tr.t[i - 1]
    ok = (grid >= tr.t[0]) & (grid <= tr.t[-1]) & (gap <= MAX_GAP_S)
    return x, y, th, ok


def min_clearance(trajs: Mapping[str, Trajectory], footprints: Mapping[str, Footprint],
                  default: Footprint | None = None) -> Clearance | None:
    """Smallest pairwise footprint distance at common times, or None with < 2 robots.

    Centre distance minus both bounding radii is a lower bound of the footprint
    distance, so candidates are checked with fcl in increasing bound order and the
    search stops once the bound exceeds the best distance found: exact, but only a
    handful of fcl calls instead of one per pair and sample.
    """
    fp_default = default or Footprint()
    ids = sorted(r for r, tr in trajs.items() if len(tr.t) >= 2)
    if len(ids) < 2:
        return None
    dts = np.concatenate([np.diff(trajs[r].t) for r in ids])
    dts = dts[dts > 0]
    step = float(np.median(dts)) if len(dts) else 0.1
    pairs: list[tuple[str, str, np.ndarray, tuple[np.ndarray, ...], tuple[np.ndarray, ...]]] = []
    bounds: list[np.ndarray] = []
    for i, a in enumerate(ids):
        for b in ids[i + 1:]:
            ta, tb = trajs[a], trajs[b]
            lo, hi = max(ta.t[0], tb.t[0]), min(ta.t[-1], tb.t[-1])
            if hi < lo:
                continue
            grid = np.arange(lo, hi + step * 0.5, step)
            pa, pb = _sample(ta, grid), _sample(tb, grid)
            ra = footprints.get(a, fp_default).bounding_radius
            rb = footprints.get(b, fp_default).bounding_radius
            lb = np.hypot(pa[0] - pb[0], pa[1] - pb[1]) - ra - rb
            lb[~(pa[3] & pb[3])] = np.inf
            pairs.append((a, b, grid, pa, pb))
            bounds.append(lb)
    if not pairs:
        return None
    which = np.concatenate([np.full(len(lb), n) for n, lb in enumerate(bounds)])
    index = np.concatenate([np.arange(len(lb)) for lb in bounds])
    allb = np.concatenate(bounds)
    best: Clearance | None = None
    for j in np.argsort(allb, kind="stable"):
        bound = allb[j]
        if not np.isfinite(bound) or (best is not None and bound >= best.distance):
            break
        a, b, grid, pa, pb = pairs[int(which[j])]
        k = int(index[j])
        oa = footprint_object(footprints.get(a, fp_default), pa[0][k], pa[1][k], pa[2][k])
        ob = footprint_object(footprints.get(b, fp_default), pb[0][k], pb[1][k], pb[2][k])
        d = objects_distance(oa, ob)
        if d <= 0.0:
            return Clearance(0.0, float(grid[k]), (a, b), overlap=True)
        if best is None or d < best.distance:
            best = Clearance(d, float(grid[k]), (a, b))
    return best


# -- text and CSV ---------------------------------------------------------------------------


def _f(v: float | None, fmt: str = ".3f") -> str:
    return "-" if v is None else format(v, fmt)


def _orders_line(a: Analysis) -> str:
    counted = sum(o.counted for o in a.orders)
    late = sum(a.not_on_time_by_code.values())
    codes = ", ".join(f"{c} {n}" for c, n in a.not_on_time_by_code.items())
    return (f"  orders {counted}: on time {counted - late}, not on time {late}"
            + (f" ({codes})" if codes else "")
            + (f"; rejected {len(a.orders) - counted}" if counted < len(a.orders) else ""))


def format_analysis(a: Analysis) -> str:
    """The human-readable report of `antfleet analyze`."""
    from fleetlog.reader import format_info

    fl = a.fleet
    # The topic table is `antfleet log info`'s; the report keeps only the file summary.
    lines = [format_info(a.info, topics=False), "",
             f"fleet (turn threshold {a.turn_threshold_rad:.3f} rad, start t={a.start:.2f} s):",
             f"  distance f1 {fl.distance_m:.3f} m   makespan f2 {fl.makespan_s:.2f} s   "
             f"turns f3 {fl.turns}   turning {fl.turning_rad:.3f} rad "
             f"(mean {fl.mean_turn_rad:.3f})   f4 {fl.f4_rad:.3f} rad   "
             f"curvature std {fl.curvature_std:.3f}",
             f"  tasks {fl.tasks}: completed {fl.completed}, on time {fl.on_time}, "
             f"late {fl.late}, unserved {fl.unserved}; completion {fl.completion_pct:.1f} %",
             _orders_line(a),
             f"  plans {fl.plans} (replans {fl.replans}), conflicts {fl.conflicts}, "
             f"replan requests {fl.replan_requests}",
             f"  order latency accepted->planned: mean {_f(a.latency_to_planned.mean)} s, "
             f"p95 {_f(a.latency_to_planned.p95)} s; accepted->done: mean "
             f"{_f(a.latency_to_done.mean)} s, p95 {_f(a.latency_to_done.p95)} s",
             "  min clearance " + ("-" if a.clearance is None else
                                   f"{a.clearance.distance:.3f} m between "
                                   f"{a.clearance.robots[0]} and {a.clearance.robots[1]} "
                                   f"at t={a.clearance.t:.2f} s"
                                   + (" (FOOTPRINTS OVERLAP)" if a.clearance.overlap else "")),
             "", f"{'robot':<10} {'dist m':>9} {'f2 s':>8} {'turns':>5} {'turn rad':>8} "
             f"{'f4':>7} {'curv sd':>7} {'tasks':>5} {'done':>4} {'ontime':>6} {'late':>4} "
             f"{'unsrv':>5} {'compl%':>6} {'replan':>6} {'confl':>5}"]
    for rid, k in a.robots.items():
        lines.append(f"{rid:<10} {k.distance_m:9.3f} {k.makespan_s:8.2f} {k.turns:5d} "
                     f"{k.turning_rad:8.3f} {k.f4_rad:7.3f} {k.curvature_std:7.3f} "
                     f"{k.tasks:5d} {k.completed:4d} {k.on_time:6d} {k.late:4d} "
                     f"{k.unserved:5d} {k.completion_pct:6.1f} {k.replans:6d} {k.conflicts:5d}")
    lines += [f"note: {n}" for n in a.notes]
    if a.invalid_messages:
        lines.append(f"note: {a.invalid_messages} messages did not match their schema")
    return "\n".join(lines)


def write_csv(a: Analysis, out_dir: str | os.PathLike[str]) -> list[str]:
    """robots.csv, tasks.csv, orders.csv and topics.csv in `out_dir`; returns the paths."""
    import csv

    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as exc:
        raise AnalysisError(f"{os.fspath(out_dir)}: cannot create CSV directory: "
                            f"{exc.strerror}") from None
    tables: dict[str, list[dict[str, Any]]] = {
        "robots.csv": [{"robot_id": r, **asdict(k)} for r, k in a.robots.items()]
        + [{"robot_id": "FLEET", **asdict(a.fleet)}],
        "tasks.csv": [asdict(t) for t in a.tasks],
        "orders.csv": [_order_dict(o) for o in a.orders],
        "topics.csv": [asdict(t) for t in a.info.topics.values()],
    }
    paths = []
    for name, rows in tables.items():
        path = os.path.join(out_dir, name)
        with open(path, "w", newline="") as fh:
            if rows:
                w = csv.DictWriter(fh, fieldnames=list(rows[0]))
                w.writeheader()
                w.writerows(rows)
        paths.append(path)
    return paths


def to_json(a: Analysis) -> str:
    def default(o: object) -> Any:
        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, tuple | set):
            return list(o)
        raise TypeError(f"cannot encode {type(o).__name__}")

    def clean(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [clean(x) for x in v]
        return v

    return json.dumps(clean(a.to_dict()), indent=2, default=default)


__all__ = ["Analysis", "Clearance", "Kpis", "OrderRow", "RunData", "Stats", "TaskRow",
           "Trajectory", "analyze", "analyze_file", "format_analysis", "load_run",
           "min_clearance", "simplify", "to_json", "write_csv"]
