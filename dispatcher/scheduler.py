"""From the dispatcher's state to robot plans: planning problem, ACO, reservations (pure).

`build_request` is cheap and runs on the core's loop; `solve` runs `planner.api.plan`
(the ACO, with a short time limit and a warm start from the current assignment)
and the reservation table, and may run on a worker thread; `rebase` trims a
computed plan to where its robot actually is when the plan goes out.

Committed legs: a robot keeps its current plan up to the first waypoint planned
at or after `now + latency` (the commit point, extended to the end of a hold
there), where `latency` is the planner's time limit plus a margin, in fleet
seconds. The planner starts the robot at the commit point at its planned time
(shifted by how far the robot is behind), so a new plan continues the old one
seamlessly. Tasks on the committed stretch stay with the robot.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import networkx as nx
import numpy as np

from planner.api import PlanResult, plan
from planner.errors import PlannerError
from planner.legs import smooth_path
from planner.motion import (
    HEADING_EPS,
    SAME_PLACE,
    TimedPoint,
    move_point,
    move_shape,
    time_path,
    wrap_angle,
)
from planner.problem import PlanningProblem, RoadmapLike, RobotStart, TaskRequest
from planner.reservations import PathTask, RobotPath, Unresolved, resolve
from planner.seq.stop import (
    FirstOf,
    MaxRuntime,
    NoImprovement,
    StopFlag,
    StoppingRule,
    StopWhen,
)
from schemas.config import AcoConfig, Footprint, Kinematics, PlannerConfig
from schemas.orders import TimeWindow
from schemas.robot import Plan, PlanTask, Pose2D, RobotMode, RobotState, Waypoint

LATENCY_MARGIN_S = 0.15  # wall seconds on top of the planner's limit until a plan is out
# A quick run (something waits: a new order, a lost robot's tasks) is insertion only:
# the robots keep their sequences and each task without a robot goes to its cheapest
# feasible place (`plan(insert_only=True)`), no search. It places the work now; a full
# ACO run follows once urgent work pauses, and replaces those plans only when it gains
# more than `AcoConfig.switch_gain`. This is what a quick run is budgeted at.
QUICK_LIMIT_S = 0.03
LEAD_M = 0.4  # a moving robot's new plan starts this far ahead of where it is thought to be
# (agents accept a plan starting within 0.75 m of them, ahead or behind)
MAX_EXTRAPOLATE_M = 0.3  # how far on from its last report a moving robot is assumed to be
AT_RISK_LATEST = 1e9  # at-risk tasks are planned with an open window (served as soon as can be)
# Fleet balance: no robot's route takes more than BALANCE_SHARE times its fair share of
# a run's free tasks (at least MIN_ROUTE_TASKS). Eq. (8) scores total distance, and its
# makespan term only the longest route, so with many tasks per station (L0 near its
# 1 m floor) the cheapest plan is a few robots doing everything: 1,000 tasks on the
# paper map went to 20 of 200 robots, 61 on one route, the other 180 idle (issue 17's
# fleet_load). With the bound they went to 131 robots; the fleet as a whole keeps room
# for BALANCE_SHARE times the tasks, so the bound decides who serves, not whether.
#
# Full runs only. A quick run plans the few robots near a new task, and the cap over
# them alone bound the routes that already held more than twice their mean: the
# insertion failed, and each such task started a full run at once (20 robots, 4
# orders/s for 300 s: 114 full runs with the cap in every run, 9 with it in full runs
# only, 10 with no cap). A quick run inserts where cheapest; the full run rebalances.
BALANCE_SHARE = 2.0
MIN_ROUTE_TASKS = 5

TaskKey = tuple[str, str]  # (order_id, task_id)


@dataclass(frozen=True)
class RobotView:
    """What the core knows of one robot when it asks for a plan."""

    robot_id: str
    kinematics: Kinematics
    footprint: Footprint
    pose: Pose2D
    plan: Plan | None = None
    reached: int = -1
    """Highest waypoint of `plan` the robot reported reaching (-1: not started)."""
    lag: float = 0.0
    """Fleet seconds the robot is behind `plan`."""
    priority: int = 0
    triggered: bool = False
    """The robot must get a new plan (it asked, or fell behind)."""
    home: tuple[float, float] | None = None
    """Where the robot parks when its tasks are done (`RobotConfig.park`), off the stations."""
    frozen: bool = False
    """Backing off from a deadlock: it keeps its plan as it is and is given no task."""
    held: bool = False
    """Left out of a quick run (far from the work it places): it keeps its plan and its
    tasks as they are, and is reserved against as it drives."""


@dataclass(frozen=True)
class OpenTask:
    order_id: str
    task_id: str
    station: str
    window: TimeWindow
    service_time: float
    robot_id: str | None = None
    at_risk: bool = False

    @property
    def key(self) -> TaskKey:
        return (self.order_id, self.task_id)


@dataclass(frozen=True)
class PlanningRequest:
    now: float
    robots: tuple[RobotView, ...]
    tasks: tuple[OpenTask, ...]
    planner: PlannerConfig
    speed: float
    seed: int = 0
    margin: float = 0.1
    observed_latency: float = 0.0
    """Fleet seconds recent planning runs took from request to result (the core tracks it)."""
    quick: bool = False
    """Place the work now (QUICK_LIMIT_S); a full run improves it later."""

    @property
    def time_limit(self) -> float:
        """Wall seconds the ACO may run."""
        limit = self.planner.aco.time_limit_s
        return min(limit, QUICK_LIMIT_S) if self.quick else limit

    @property
    def latency(self) -> float:
        """Fleet seconds until a plan computed now reaches the robots."""
        configured = (self.time_limit + LATENCY_MARGIN_S) * self.speed
        return max(configured, 1.25 * self.observed_latency)


@dataclass(frozen=True)
class PlannedTask:
    order_id: str
    task_id: str
    waypoint_index: int
    window: TimeWindow
    service_time: float
    eta: float

    @property
    def key(self) -> TaskKey:
        return (self.order_id, self.task_id)


@dataclass(frozen=True)
class RobotOutcome:
    robot_id: str
    waypoints: tuple[Waypoint, ...]
    tasks: tuple[PlannedTask, ...]
    changed: bool
    base_revision: int | None
    """Revision of the plan the committed prefix was cut from (None: no plan)."""
    base_index: int
    """Waypoint of that plan the new waypoint 0 is (the robot's `reached` then)."""
    commit_index: int = 0
    """Last waypoint of the committed stretch (the part copied from that plan)."""


@dataclass(frozen=True)
class PlanningOutcome:
    now: float
    robots: dict[str, RobotOutcome]
    unserved: dict[TaskKey, str] = field(default_factory=dict)
    seconds: float = 0.0
    waits: int = 0
    unresolved: tuple[Unresolved, ...] = ()


@dataclass
class _Commit:
    prefix: list[TimedPoint]
    prefix_tasks: list[tuple[OpenTask, int]]  # task, index in prefix
    start: RobotStart
    later: list[TaskKey]  # the old plan's tasks after the commit point, in order
    base_index: int
    passed: list[TaskKey]  # open tasks whose stop the robot has left: never planned again


def _timed(w: Waypoint, lag: float = 0.0) -> TimedPoint:
    return TimedPoint(w.x, w.y, w.theta, w.t + lag, w.reverse, w.curvature)


def commit(view: RobotView, open_tasks: Mapping[TaskKey, OpenTask], now: float,
           latency: float) -> _Commit:
    """The committed stretch of `view`'s plan and where the planner starts it."""
    kin, fp = view.kinematics, view.footprint
    p = view.plan
    horizon = now + latency
    if p is None or not p.waypoints or view.reached >= len(p.waypoints) - 1:
        pose = view.pose
        start = RobotStart(view.robot_id, pose.x, pose.y, pose.theta, horizon, kin, fp)
        return _Commit([], [], start, [], max(view.reached, 0), [])
    wps = p.waypoints
    first = max(view.reached, 0)
    lag = max(view.lag, 0.0)
    k = next((i for i in range(first, len(wps)) if wps[i].t + lag >= horizon), len(wps) - 1)
    # Never inside a curve: the new route starts at rest with a straight move, which
    # would stop the robot mid-arc (and its time there assumed it drove on).
    while k + 1 < len(wps) and wps[k + 1].curvature != 0.0:
        k += 1
    while k + 1 < len(wps) and _same(wps[k], wps[k + 1]):
        k += 1
    prefix = [_timed(w, lag) for w in wps[first:k + 1]]
    prefix_tasks, later, passed = [], [], []
    for task in sorted(p.tasks, key=lambda pt: pt.waypoint_index):
        key = (task.order_id, task.task_id)
        ot = open_tasks.get(key)
        if ot is None:
            continue
        if task.waypoint_index > k:
            later.append(key)
        elif task.waypoint_index >= first:
            prefix_tasks.append((ot, task.waypoint_index - first))
        elif _still_at_stop(wps, task.waypoint_index, first):
            # The robot has not left this task's stop: running late, it reached the
            # stop's later hold waypoints while it may still serve this task (several
            # tasks at one station). Dropping it from the plan would strand it.
            prefix_tasks.append((ot, 0))
        else:
            passed.append(key)  # served already; its task_done is on its way
    end = prefix[-1]
    start = RobotStart(view.robot_id, end.x, end.y, end.theta, max(end.t, now), kin, fp)
    return _Commit(prefix, prefix_tasks, start, later, first, passed)


def _still_at_stop(wps: Sequence[Waypoint], task_index: int, reached: int) -> bool:
    """True when waypoints task_index..reached are one stop the robot has not left.

    `reached` counts a stop's last waypoint only when the robot leaves it, so the
    robot is still there while a further waypoint at the same place follows.
    """
    if reached + 1 >= len(wps) or not _same(wps[reached], wps[reached + 1]):
        return False
    return all(_same(wps[j], wps[reached]) for j in range(task_index, reached))


def _same(a: Waypoint | TimedPoint, b: Waypoint | TimedPoint) -> bool:
    return math.hypot(a.x - b.x, a.y - b.y) <= SAME_PLACE


def solve(req: PlanningRequest, roadmap: RoadmapLike,
          hurry: StopFlag | Callable[[], bool] | None = None) -> PlanningOutcome:
    """Plan every robot of `req`: assignment and sequence by ACO, then reservations.

    `hurry` turning true stops the ACO with its best so far: a `StopFlag` inside its
    local search too, a callable at its next iteration."""
    open_tasks = {t.key: t for t in req.tasks}
    commits = {v.robot_id: commit(v, open_tasks, req.now, req.latency) for v in req.robots
               if not v.frozen and not v.held}
    committed = {ot.key for c in commits.values() for ot, _ in c.prefix_tasks}
    committed |= {k for c in commits.values() for k in c.passed}
    kept = {v.robot_id for v in req.robots if v.held}
    committed |= {t.key for t in req.tasks if t.robot_id in kept}
    free = [t for t in req.tasks if t.key not in committed]
    ids = {t.key: f"k{i}" for i, t in enumerate(free)}
    back = {v: k for k, v in ids.items()}
    requests = [TaskRequest(ids[t.key], t.order_id, t.station, t.window.earliest,
                            AT_RISK_LATEST if t.at_risk else t.window.latest, t.service_time)
                for t in free]
    problem = PlanningProblem(roadmap, tuple(c.start for c in commits.values()),
                              tuple(requests), req.planner.weights, req.planner.turn_threshold_rad,
                              max_tasks_per_robot=None if req.quick
                              else route_cap(len(requests), len(commits)))
    warm = {rid: [ids[k] for k in c.later if k in ids] for rid, c in commits.items()}
    aco: AcoConfig = req.planner.aco
    rules: list[StoppingRule] = [MaxRuntime(req.time_limit), NoImprovement(aco.no_improvement)]
    if isinstance(hurry, StopFlag):
        rules.append(hurry)
    elif hurry is not None:
        rules.append(StopWhen(hurry))
    result: PlanResult = plan(problem, FirstOf(*rules), seed=req.seed, params=aco, warm_start=warm,
                              insert_only=req.quick)

    views = {v.robot_id: v for v in req.robots}
    staged: dict[str, tuple[list[TimedPoint], list[tuple[OpenTask, int]], bool, int]] = {
        v.robot_id: ([], [], False, 0) for v in req.robots
        if (v.frozen or v.held) and v.plan is not None}
    for v in req.robots:
        if v.held and v.plan is None:  # parked where it stands
            staged[v.robot_id] = ([TimedPoint(v.pose.x, v.pose.y, v.pose.theta, req.now)], [],
                                  False, 0)
    for rid, c in commits.items():
        route = result.routes.get(rid)
        rwps = list(route.waypoints) if route is not None else []
        if c.prefix:
            offset = len(c.prefix) - 1
            wps = c.prefix + rwps[1:]
        else:
            offset = 0
            wps = rwps or [TimedPoint(c.start.x, c.start.y, c.start.theta, c.start.ready_at)]
        tasks = list(c.prefix_tasks)
        if route is not None:
            for rt in route.tasks:
                tasks.append((open_tasks[back[rt.task_id]], rt.waypoint_index + offset))
        view = views[rid]
        if view.home is not None:
            wps += home_leg(roadmap, wps[-1], view.home, view.kinematics)
        old = _old_sequence(view, open_tasks)
        new = [ot.key for ot, _ in tasks]
        # A new destination counts too: an idle robot sent to its park has no new task.
        changed = view.triggered or new != old or not _same(wps[-1], _destination(view))
        staged[rid] = (wps, tasks, changed, offset)

    order = sorted(staged, key=lambda r: (staged[r][2], -views[r].priority, r))
    paths = []
    for rid in order:
        wps, tasks, changed, offset = staged[rid]
        view = views[rid]
        if not changed and view.plan is not None:
            # Unchanged: reserve the plan the robot already drives, as it is.
            wps = [_timed(w, max(view.lag, 0.0))
                   for w in view.plan.waypoints[max(view.reached, 0):]]
            base = max(view.reached, 0)
            tasks = [(open_tasks[(t.order_id, t.task_id)], t.waypoint_index - base)
                     for t in view.plan.tasks
                     if (t.order_id, t.task_id) in open_tasks and t.waypoint_index >= base]
            fixed = len(wps) - 1
        else:
            fixed = offset
        staged[rid] = (wps, tasks, changed, offset)
        paths.append(RobotPath(
            rid, tuple(wps),
            tuple(PathTask(i, ot.window.earliest, ot.service_time) for ot, i in tasks),
            view.footprint.bounding_radius, view.kinematics, fixed_until=fixed,
            settled=not changed and view.plan is not None))
    res = resolve(paths, margin=req.margin)

    outcomes: dict[str, RobotOutcome] = {}
    for rid in order:
        _, tasks, changed, _ = staged[rid]
        rp = res.paths[rid]
        waypoints = tuple(Waypoint(x=w.x, y=w.y, theta=w.theta, t=min(max(w.t, 0.0), 1e9),
                                   reverse=w.reverse, curvature=w.curvature)
                          for w in rp.waypoints)
        planned = tuple(
            PlannedTask(ot.order_id, ot.task_id, i, ot.window, ot.service_time, eta)
            for (ot, _), i, eta in zip(tasks, rp.task_indices, rp.task_arrivals, strict=True))
        view = views[rid]
        outcomes[rid] = RobotOutcome(
            rid, waypoints, planned, changed or rp.waits > 0,
            view.plan.revision if view.plan is not None else None,
            commits[rid].base_index if rid in commits else max(view.reached, 0),
            max(len(commits[rid].prefix) - 1, 0) if rid in commits else 0)
    unserved = {back[tid]: reason for tid, reason in result.unserved.items()}
    return PlanningOutcome(req.now, outcomes, unserved, result.seconds, res.waits,
                           res.unresolved)


def route_cap(tasks: int, robots: int) -> int:
    """The most free tasks one robot's route may take in a run (see BALANCE_SHARE)."""
    return max(MIN_ROUTE_TASKS, math.ceil(BALANCE_SHARE * tasks / max(robots, 1)))


def home_leg(roadmap: RoadmapLike, last: TimedPoint, home: tuple[float, float],
             kin: Kinematics) -> list[TimedPoint]:
    """The timed drive from `last` back to `home` over the roadmap ([] if there already).

    Robots park at home rather than on the station of their last task, where they
    would stand in the way of the next robot sent there (the reservation table
    cannot move a parked robot, and agents hold a standing peer static).
    """
    try:
        a = roadmap.nearest_node(last.x, last.y)
        b = roadmap.nearest_node(*home)
        nodes = nx.shortest_path(roadmap.graph, a, b, weight="length")
    except (PlannerError, nx.NetworkXNoPath):
        return []
    xy = np.asarray(roadmap.positions)[np.asarray(nodes, dtype=np.int64)].reshape(-1, 2)
    if math.hypot(xy[-1, 0] - last.x, xy[-1, 1] - last.y) <= SAME_PLACE:
        return []
    if math.hypot(xy[0, 0] - last.x, xy[0, 1] - last.y) <= SAME_PLACE:
        xy = xy[1:]
    pts, kappa = smooth_path(roadmap, np.vstack([[last.x, last.y], xy]), kin)
    return time_path(pts, last.theta, last.t, kin, curvature=kappa)[1:]


def _destination(view: RobotView) -> Waypoint | TimedPoint:
    """Where the robot's current plan leaves it (where it stands, without one)."""
    if view.plan is not None and view.plan.waypoints:
        return view.plan.waypoints[-1]
    return TimedPoint(view.pose.x, view.pose.y, view.pose.theta, 0.0)


def _old_sequence(view: RobotView, open_tasks: Mapping[TaskKey, OpenTask]) -> list[TaskKey]:
    """The open tasks still ahead on the robot's current plan, in plan order."""
    if view.plan is None:
        return []
    base = max(view.reached, 0)
    return [(t.order_id, t.task_id)
            for t in sorted(view.plan.tasks, key=lambda pt: pt.waypoint_index)
            if (t.order_id, t.task_id) in open_tasks and t.waypoint_index >= base]


@dataclass(frozen=True)
class Rebased:
    waypoints: list[Waypoint]
    tasks: list[PlanTask]


def rebase(out: RobotOutcome, state: RobotState | None, now: float,
           in_service: Mapping[TaskKey, float], delivery: float = 0.0) -> Rebased | None:
    """Trim a computed plan to where its robot is now; None when it has gone past it.

    Waypoints the robot has passed since the plan was requested are dropped. A
    moving robot gets a lead point `LEAD_M` ahead of it on its path as the first
    waypoint (agents accept a plan only if it starts near them). A task being
    served keeps its remaining service time (`in_service`: key -> service end),
    so the agent does not serve it again in full. A robot standing at a stop it
    leaves within `delivery` fleet seconds (about when the plan reaches it) is
    treated as moving on.
    """
    wps = list(out.waypoints)
    tasks = list(out.tasks)
    cut = 0
    moving = False
    on_plan = (state is not None and out.base_revision is not None
               and state.revision == out.base_revision)
    if (out.base_revision is not None and state is not None and state.revision is not None
            and state.revision > out.base_revision):
        # The robot has moved on to a later plan than the one this was cut from: its
        # indices say nothing here. Better a fresh plan than one starting where it was.
        return None
    if on_plan:
        assert state is not None
        cut = max(state.waypoint_index - out.base_index, 0)
        if out.base_revision is not None and cut > out.commit_index:
            # Planning took longer than the commit horizon: the robot drove past the
            # commit point on its old plan, where the new route no longer matches it.
            return None
        moving = state.speed > 0.01 or state.mode == RobotMode.MOVING
    if cut >= len(wps):
        return None
    if on_plan and not moving:
        last = cut
        while last + 1 < len(wps) and _same(wps[last + 1], wps[cut]):
            last += 1
        moving = last + 1 < len(wps) and wps[last].t <= now + delivery and not any(
            cut <= t.waypoint_index <= last for t in tasks)
    first: list[Waypoint] = []
    at_point = state is None or math.hypot(state.pose.x - wps[cut].x,
                                           state.pose.y - wps[cut].y) <= 0.05
    if on_plan and (moving or not at_point):
        assert state is not None
        # Between waypoints cut and cut+1: start at (or a little ahead of) the robot.
        nxt = cut + 1
        while nxt < len(wps) and _same(wps[nxt], wps[cut]):
            nxt += 1
        if nxt >= len(wps):
            return None
        a, b = wps[nxt - 1], wps[nxt]
        seg = _move_length(a, b)
        chord = math.hypot(b.x - a.x, b.y - a.y)
        s = ((state.pose.x - a.x) * (b.x - a.x) + (state.pose.y - a.y) * (b.y - a.y)) / chord
        # Not clamped at 0: a report from just before `a` still measures the lead from it.
        s = min(s, seg)
        ahead = 0.0
        if moving:
            # Where it will be when the plan arrives: on from its (older) report, plus the lead.
            ahead = min(state.speed * max(0.0, now - state.stamp), MAX_EXTRAPOLATE_M) + LEAD_M
        s += ahead
        if s < 0.0:
            # Still short of `a` even with the lead: the robot is on its lead-in to the plan
            # (the stretch an agent drives from where it took the plan to waypoint 0).
            # Starting at `a` would put the first waypoint out of the agent's reach.
            return _from_lead_in(wps, tasks, cut, state, now, ahead, in_service)
        tasks_at = {t.waypoint_index for t in tasks}
        # Walk on along the run (straight, or through curves) while the lead is past the
        # segment's end.
        while s >= seg - 0.05 and nxt + 1 < len(wps) and nxt not in tasks_at \
                and not _same(wps[nxt + 1], b) and _drives_on(a, b, wps[nxt + 1]):
            s -= seg
            nxt += 1
            a, b = wps[nxt - 1], wps[nxt]
            seg = _move_length(a, b)
        if s < seg - 0.05:
            first = [_lead_point(a, b, max(s, 0.0) / seg)]
        cut = nxt
    else:
        # Standing at a stop: keep the whole stop (its tasks are served from there).
        while cut > 0 and _same(wps[cut - 1], wps[cut]):
            cut -= 1
    return _rebased(first, wps, cut, tasks, now, in_service)


def _move_length(a: Waypoint, b: Waypoint) -> float:
    """Metres of the move from a to b (an arc's length when b has a curvature)."""
    if b.curvature == 0.0:
        return math.hypot(b.x - a.x, b.y - a.y)
    return move_shape(a.x, a.y, b.x, b.y, b.curvature)[2]


def _drives_on(a: Waypoint, b: Waypoint, c: Waypoint) -> bool:
    """The robot goes on from move a-b into b-c without stopping (same heading, or tangents
    that meet)."""
    if b.curvature == 0.0 and c.curvature == 0.0:
        return abs(wrap_angle(c.theta - b.theta)) < HEADING_EPS
    end = move_shape(a.x, a.y, b.x, b.y, b.curvature)[1]
    start = move_shape(b.x, b.y, c.x, c.y, c.curvature)[0]
    return abs(wrap_angle(start - end)) < HEADING_EPS


def _lead_point(a: Waypoint, b: Waypoint, f: float) -> Waypoint:
    """The point a fraction `f` of the way along the move from a to b (on the arc when b has
    a curvature, the rest of which then still leads to b), timed in proportion."""
    t = min(max(a.t + f * (b.t - a.t), 0.0), 1e9)
    if b.curvature == 0.0:
        return Waypoint(x=a.x + f * (b.x - a.x), y=a.y + f * (b.y - a.y), theta=b.theta, t=t)
    h0, _, length = move_shape(a.x, a.y, b.x, b.y, b.curvature)
    x, y, h = move_point(a.x, a.y, h0, b.curvature, f * length)
    return Waypoint(x=x, y=y, theta=h, t=t)


def _rebased(first: list[Waypoint], wps: list[Waypoint], cut: int, tasks: list[PlannedTask],
             now: float, in_service: Mapping[TaskKey, float]) -> Rebased:
    """`first` then the computed plan from waypoint `cut` on, with the tasks still on it."""
    kept = first + wps[cut:]
    shift = len(first) - cut
    plan_tasks: list[PlanTask] = []
    for t in tasks:
        i = t.waypoint_index + shift
        if t.waypoint_index < cut:
            continue
        service = t.service_time
        end = in_service.get(t.key)
        if end is not None:
            service = max(0.0, min(service, end - now))
        plan_tasks.append(PlanTask(task_id=t.task_id, order_id=t.order_id, waypoint_index=i,
                                   window=t.window, service_time=service))
    return Rebased(kept, plan_tasks)


def _from_lead_in(wps: list[Waypoint], tasks: list[PlannedTask], cut: int, state: RobotState,
                  now: float, ahead: float, in_service: Mapping[TaskKey, float]) -> Rebased:
    """The plan from `cut` on, led in by a point `ahead` of the robot towards it."""
    a = wps[cut]
    dx, dy = a.x - state.pose.x, a.y - state.pose.y
    d = math.hypot(dx, dy)
    f = min(ahead, d) / d if d > 1e-9 else 0.0
    lead = Waypoint(x=state.pose.x + f * dx, y=state.pose.y + f * dy,
                    theta=math.atan2(dy, dx) if d > 1e-9 else a.theta,
                    t=min(max(min(now, a.t), 0.0), 1e9))
    return _rebased([lead], wps, cut, tasks, now, in_service)


__all__ = [
    "LATENCY_MARGIN_S", "QUICK_LIMIT_S", "OpenTask", "PlannedTask", "PlanningOutcome",
    "BALANCE_SHARE", "MIN_ROUTE_TASKS", "PlanningRequest", "Rebased", "RobotOutcome", "RobotView",
    "TaskKey", "commit", "rebase", "route_cap",
    "solve",
]


def warm_up(roadmap: RoadmapLike, kinematics: Kinematics, footprint: Footprint) -> float:
    """Run one tiny plan so the planner's compiled kernels are loaded before orders come.

    The first call in a process loads (or, with a cold cache, compiles) them,
    which would otherwise delay the first plan by seconds. Returns seconds taken.
    """
    import time

    from planner.seq.stop import MaxIterations

    t0 = time.perf_counter()
    names = sorted(roadmap.stations)
    if not names:
        return 0.0
    x, y = roadmap.positions[roadmap.stations[names[0]]]
    robot = RobotStart("warm-up", float(x), float(y), 0.0, 0.0, kinematics, footprint)
    tasks = tuple(TaskRequest(f"w{i}", "warm-up", n, 0.0, 1e6) for i, n in enumerate(names[-2:]))
    plan(PlanningProblem(roadmap, (robot,), tasks), MaxIterations(2), seed=0)
    return time.perf_counter() - t0
