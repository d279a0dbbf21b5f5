"""Pure simulation of a robot following a `Plan` (shared Plan semantics, planner/motion.py).

A plan is cut into legs: the robot stands at a stop point, leaves when fleet
time reaches the `t` of the last waypoint there (and its service is done),
turns in place, then drives one run rest to rest (rear first to a
waypoint marked `reverse`). Runs end at
corners, at holds (repeated points) and at task waypoints, exactly where
`planner.motion.time_path` makes the robot stop, so an undisturbed robot is
at every waypoint at its planned `t`. A run is straight, or, where waypoints carry
a curvature (blended plans), a chain of straight and arc moves whose tangents meet:
the robot then turns while it drives (yaw rate = speed x curvature), at the speeds
planner.motion's curve model allows (`CurveProfile`), the same the plan was timed by.

Positions are analytic in time (no integration error): `advance(state, t)`
gives the state at any later time, whatever the tick rate. A gate says whether
the robot may move ("go"), must slow to a halt ("brake": conflict yield), or
stops dead ("freeze": e-stop, stall). A run interrupted by a halt resumes with
a fresh rest-to-rest profile to its end.

`MotionState.waypoint_index` (reported in RobotState) is the highest waypoint
index the robot has reached: points inside a run as it passes them; at a stop
its first index on arrival, then each duplicate whose `t` has come, except the
stop's final index, which counts only when the robot leaves (so a dispatcher
comparing `t` of the next waypoint with the clock sees a planned hold as on
time, and a late service as late).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from enum import StrEnum
from typing import Literal

from planner.motion import (
    HEADING_EPS,
    SAME_PLACE,
    CurveProfile,
    RunProfile,
    braking_distance,
    curve_speed,
    move_point,
    move_shape,
    rotation_time,
    wrap_angle,
)
from schemas.config import Kinematics
from schemas.robot import Plan, PlanTask, RobotMode, Waypoint

ALIGN_TOL = 0.2  # rad; a moving robot keeps its speed into a lead-in this close to its heading

Gate = Literal["go", "brake", "freeze"]


def scaled(kin: Kinematics, factor: float) -> Kinematics:
    """Kinematics slowed by `factor` (speed and rotation rate; braking stays as good)."""
    if factor == 1.0:
        return kin
    return kin.model_copy(update={"max_speed": kin.max_speed * factor,
                                  "rotation_rate": kin.rotation_rate * factor})


Piece = tuple[float, float, float, float, float, float]
"""A move of a curved run: (distance at its start, x, y, start tangent, curvature, length)."""
Profile = RunProfile | CurveProfile


@dataclass(frozen=True)
class Leg:
    """Leave the stop point (x0, y0), turn to `heading`, drive `length` metres straight.

    `depart_t` is the planned departure (the `t` of the last waypoint at the
    start point; -inf for the lead-in to the plan's first waypoint).
    `hold_index` is that waypoint's index (None for lead-in and braking legs),
    `end_index` the waypoint reached at the end (None for a braking leg), and
    `marks` the (waypoint index, distance) of every waypoint inside the run.
    `reverse`: driven rear first, the body facing `heading` + pi (`facing`).
    `pieces`: a curved run's moves (`heading` is then the first one's start tangent);
    empty for a straight run.
    """

    x0: float
    y0: float
    heading: float
    length: float
    depart_t: float
    hold_index: int | None
    end_index: int | None
    marks: tuple[tuple[int, float], ...] = ()
    reverse: bool = False
    pieces: tuple[Piece, ...] = ()

    @property
    def facing(self) -> float:
        """The body's heading at the leg's start."""
        return wrap_angle(self.heading + math.pi) if self.reverse else self.heading

    def point(self, s: float) -> tuple[float, float]:
        if self.pieces:
            x, y, _ = self.pose(s)
            return x, y
        return (self.x0 + s * math.cos(self.heading), self.y0 + s * math.sin(self.heading))

    def pose(self, s: float) -> tuple[float, float, float]:
        """(x, y, body heading) `s` metres into the leg."""
        if not self.pieces:
            x, y = self.point(s)
            return x, y, self.facing
        s0, x0, y0, h0, k, _ = self.pieces[self._piece(s)]
        x, y, h = move_point(x0, y0, h0, k, s - s0)
        return x, y, wrap_angle(h + math.pi) if self.reverse else h

    def _piece(self, s: float) -> int:
        q = 0
        while q + 1 < len(self.pieces) and self.pieces[q + 1][0] <= s:
            q += 1
        return q

    def profile(self, s_from: float, length: float, v0: float, kin: Kinematics) -> Profile:
        """The run's speed profile from `s_from` over `length`, starting at speed `v0`."""
        if not self.pieces:
            return RunProfile.build(length, v0, kin)
        lengths, caps = [], []
        end = s_from + length
        for s0, _, _, _, k, piece in self.pieces:
            a, b = max(s0, s_from), min(s0 + piece, end)
            if b > a:
                lengths.append(b - a)
                caps.append(curve_speed(k, kin.max_speed, kin.rotation_rate,
                                        kin.max_lateral_accel))
        if not lengths:
            return RunProfile.build(0.0, 0.0, kin)
        return CurveProfile.build(lengths, caps, v0, kin)

    def locate(self, x: float, y: float) -> float:
        """The distance into the leg of the point of it nearest to (x, y)."""
        if not self.pieces:
            s = (x - self.x0) * math.cos(self.heading) + (y - self.y0) * math.sin(self.heading)
            return min(max(s, 0.0), self.length)
        best, at = math.inf, 0.0
        for s0, x0, y0, h0, k, piece in self.pieces:
            u = _nearest_on_move(x0, y0, h0, k, piece, x, y)
            px, py, _ = move_point(x0, y0, h0, k, u)
            d = math.hypot(px - x, py - y)
            if d < best:
                best, at = d, s0 + u
        return at


def _nearest_on_move(x0: float, y0: float, h0: float, kappa: float, length: float, x: float,
                     y: float) -> float:
    """The distance along a move (leaving (x0, y0) with tangent h0) of its point nearest
    to (x, y): the projection on a line, the angle about an arc's centre."""
    if kappa == 0.0:
        u = (x - x0) * math.cos(h0) + (y - y0) * math.sin(h0)
        return min(max(u, 0.0), length)
    cx, cy = x0 - math.sin(h0) / kappa, y0 + math.cos(h0) / kappa
    turn = math.atan2(y - cy, x - cx) - math.atan2(y0 - cy, x0 - cx)
    u = (turn if kappa > 0.0 else -turn) % (2.0 * math.pi) / abs(kappa)
    if u <= length:
        return u
    # Past the arc's end: the nearer of its two ends.
    ex, ey, _ = move_point(x0, y0, h0, kappa, length)
    return length if math.hypot(ex - x, ey - y) < math.hypot(x0 - x, y0 - y) else 0.0


@dataclass(frozen=True)
class Service:
    """A task served at a stop: [start, end) in fleet seconds."""

    task: int  # index into Route.tasks
    start: float
    end: float


@dataclass(frozen=True)
class Visit:
    """The robot standing at a plan stop: when it came, what it serves, when it may leave."""

    arrive_t: float
    first_index: int
    last_index: int
    services: tuple[Service, ...]
    depart_t: float
    emitted: int = 0  # service events (started, done per task) already reported


@dataclass(frozen=True)
class MotionEvent:
    """Task progress found while advancing: kind is task_arrived/task_started/task_done."""

    kind: str
    t: float
    task: PlanTask


@dataclass(frozen=True)
class Route:
    """A plan cut into legs, plus what each stop serves."""

    plan: Plan | None
    legs: tuple[Leg, ...]
    tasks: tuple[PlanTask, ...]  # sorted by waypoint index

    @classmethod
    def from_plan(cls, plan: Plan | None, prefix: tuple[Leg, ...] = ()) -> Route:
        if plan is None:
            return cls(None, prefix, ())
        tasks = tuple(sorted(plan.tasks, key=lambda k: k.waypoint_index))
        return cls(plan, prefix + _plan_legs(plan, {k.waypoint_index for k in tasks}), tasks)

    def stop_last(self, index: int) -> int:
        """The last waypoint index at the same place as waypoint `index`."""
        assert self.plan is not None
        wps = self.plan.waypoints
        b = index
        while b + 1 < len(wps) and _same(wps[b + 1].x, wps[b + 1].y, wps[index].x, wps[index].y):
            b += 1
        return b

    def visit(self, index: int, arrive_t: float, done_before: int) -> Visit:
        """Arrive at the stop of waypoint `index` at `arrive_t`: schedule its services.

        Service starts no earlier than the window opens and lasts the task's
        service time even when the robot is late (the hold's planned end alone
        would cut it short).
        """
        assert self.plan is not None
        last = self.stop_last(index)
        services: list[Service] = []
        free = arrive_t
        for k, task in enumerate(self.tasks):
            if k >= done_before and index <= task.waypoint_index <= last:
                start = max(free, task.window.earliest)
                services.append(Service(k, start, start + task.service_time))
                free = start + task.service_time
        depart = max(self.plan.waypoints[last].t, free)
        return Visit(arrive_t, index, last, tuple(services), depart)


def _lead_in(x: float, y: float, theta: float, v: float, w0: Waypoint, kin: Kinematics,
             curved: bool) -> tuple[list[Leg], bool]:
    """The legs from the robot's pose (at speed v) to a plan's first waypoint, and whether
    the robot drives into them at speed (MotionState.adopt)."""
    prefix: list[Leg] = []
    start_running = False
    dist = math.hypot(w0.x - x, w0.y - y)
    lead_heading = math.atan2(w0.y - y, w0.x - x) if dist > SAME_PLACE else theta
    if v > 0.0:
        arc = _lead_arc(x, y, theta, w0, kin) if curved and dist > SAME_PLACE else None
        if dist > SAME_PLACE and abs(wrap_angle(lead_heading - theta)) <= ALIGN_TOL:
            lead_heading = theta if abs(wrap_angle(lead_heading - theta)) < HEADING_EPS \
                else lead_heading
            start_running = True
        elif arc is not None:
            return [arc], True
        else:
            brake = braking_distance(v, kin)
            bx, by = x + brake * math.cos(theta), y + brake * math.sin(theta)
            dist = math.hypot(w0.x - bx, w0.y - by)
            # Braking onto the first waypoint itself counts as arriving there.
            prefix.append(Leg(x, y, theta, brake, -math.inf, None,
                              0 if dist <= SAME_PLACE else None))
            lead_heading = math.atan2(w0.y - by, w0.x - bx)
            x, y = bx, by
            start_running = True
    if dist > SAME_PLACE:
        prefix.append(Leg(x, y, lead_heading, dist, -math.inf, None, 0, ((0, dist),)))
    return prefix, start_running


def _lead_arc(x: float, y: float, theta: float, w0: Waypoint, kin: Kinematics) -> Leg | None:
    """The arc leaving (x, y) along `theta` through w0, when the robot may drive it (no
    tighter than max_curvature, turning less than a right angle) and it arrives about
    as w0 is headed: a robot given a new plan in a curve drives on round it."""
    chord = math.atan2(w0.y - y, w0.x - x)
    half = wrap_angle(chord - theta)
    dist = math.hypot(w0.x - x, w0.y - y)
    kappa = 2.0 * math.sin(half) / dist
    if abs(half) >= math.pi / 4 or abs(kappa) > kin.max_curvature or \
            abs(wrap_angle(theta + 2.0 * half - w0.theta)) > ALIGN_TOL:
        return None
    length = dist if half == 0.0 else abs(2.0 * half / kappa)
    return Leg(x, y, theta, length, -math.inf, None, 0, ((0, length),),
               pieces=((0.0, x, y, theta, kappa, length),))


def _same(x0: float, y0: float, x1: float, y1: float) -> bool:
    return math.hypot(x1 - x0, y1 - y0) <= SAME_PLACE


def _plan_legs(plan: Plan, task_indices: set[int]) -> tuple[Leg, ...]:
    wps = plan.waypoints
    n = len(wps)
    legs: list[Leg] = []
    curved = any(w.curvature != 0.0 for w in wps)  # a blended plan: runs go through arcs
    i = 0
    while i < n:
        b = i
        while b + 1 < n and _same(wps[b + 1].x, wps[b + 1].y, wps[i].x, wps[i].y):
            b += 1
        if b == n - 1:
            break
        if curved:
            leg = _curved_leg(wps, b, task_indices)
            legs.append(leg)
            i = leg.end_index if leg.end_index is not None else n
            continue
        h = math.atan2(wps[b + 1].y - wps[b].y, wps[b + 1].x - wps[b].x)
        back = wps[b + 1].reverse
        marks: list[tuple[int, float]] = []
        s = math.hypot(wps[b + 1].x - wps[b].x, wps[b + 1].y - wps[b].y)
        marks.append((b + 1, s))
        j = b + 1
        # Extend the straight run as planner.motion.time_path does; a task point always stops.
        while j < n - 1 and j not in task_indices and wps[j + 1].reverse == back \
                and not _same(wps[j].x, wps[j].y, wps[j + 1].x, wps[j + 1].y):
            hj = math.atan2(wps[j + 1].y - wps[j].y, wps[j + 1].x - wps[j].x)
            if abs(wrap_angle(hj - h)) >= HEADING_EPS:
                break
            s += math.hypot(wps[j + 1].x - wps[j].x, wps[j + 1].y - wps[j].y)
            j += 1
            marks.append((j, s))
        legs.append(Leg(wps[b].x, wps[b].y, h, s, wps[b].t, b, j, tuple(marks), back))
        i = j
    return tuple(legs)


def _curved_leg(wps: Sequence[Waypoint], b: int, task_indices: set[int]) -> Leg:
    """The run leaving stop waypoint `b` of a plan with arcs: on through every waypoint
    where the tangents meet (as planner.motion.curve_schedule times it)."""
    n = len(wps)
    back = wps[b + 1].reverse
    pieces: list[Piece] = []
    marks: list[tuple[int, float]] = []
    s, j, end = 0.0, b, math.nan
    while j < n - 1 and not _same(wps[j].x, wps[j].y, wps[j + 1].x, wps[j + 1].y) \
            and wps[j + 1].reverse == back:
        a, c = wps[j], wps[j + 1]
        h0, h1, length = move_shape(a.x, a.y, c.x, c.y, c.curvature)
        if pieces and (j in task_indices or abs(wrap_angle(h0 - end)) >= HEADING_EPS):
            break
        pieces.append((s, a.x, a.y, h0, c.curvature, length))
        s += length
        end = h1
        j += 1
        marks.append((j, s))
    curved = any(p[4] != 0.0 for p in pieces)
    return Leg(wps[b].x, wps[b].y, pieces[0][3], s, wps[b].t, b, j, tuple(marks), back,
               tuple(pieces) if curved else ())


class Phase(StrEnum):
    HOLD = "hold"  # standing at the start of leg `leg` (or at the final stop)
    ROTATE = "rotate"
    RUN = "run"
    DONE = "done"  # no plan, or the plan is finished


@dataclass(frozen=True)
class MotionState:
    """Where the robot is on its route at fleet time `t`."""

    route: Route
    t: float
    x: float
    y: float
    theta: float
    speed: float = 0.0
    phase: Phase = Phase.DONE
    leg: int = 0
    t0: float = 0.0  # anchor of the current rotation or run profile
    theta0: float = 0.0
    s0: float = 0.0  # RUN: distance along the leg at t0
    profile: Profile | None = None  # RUN: None while halted mid-run
    braking: bool = False
    waypoint_index: int = 0
    visit: Visit | None = None
    tasks_done: int = 0

    @classmethod
    def idle(cls, x: float, y: float, theta: float, t: float) -> MotionState:
        return cls(Route.from_plan(None), t, x, y, theta)

    @classmethod
    def adopt(cls, plan: Plan, current: MotionState, t: float, kin: Kinematics) -> MotionState:
        """Start following `plan` at time `t` from where `current` is, as smoothly as it can.

        A robot at rest turns and drives to the first waypoint (the lead-in).
        A moving robot keeps its speed into the lead-in when it points the
        right way (or, on a blended plan, when an arc no tighter than it may drive
        leads there from its heading: it was on a curve), else it first brakes
        along its heading.
        """
        x, y, theta, v = current.x, current.y, current.theta, current.speed
        if not plan.waypoints:
            # An empty plan means "stop here": the robot halts (a sim can) and reports it.
            return cls(Route.from_plan(plan), t, x, y, theta)
        curved = any(w.curvature != 0.0 for w in plan.waypoints)
        prefix, start_running = _lead_in(x, y, theta, v, plan.waypoints[0], kin, curved)
        route = Route.from_plan(plan, tuple(prefix))
        base = cls(route, t, current.x, current.y, theta, phase=Phase.HOLD)
        if start_running:
            first = route.legs[0]
            return replace(base, phase=Phase.RUN, speed=v, t0=t, s0=0.0,
                           profile=first.profile(0.0, first.length, v, kin))
        if not prefix:
            # Already at the first waypoint: that stop's tasks begin now.
            base = replace(base, visit=route.visit(0, t, 0))
            if not route.legs:
                return base
        return base

    @classmethod
    def from_report(cls, plan: Plan | None, x: float, y: float, theta: float, speed: float,
                    waypoint_index: int, mode: RobotMode, t: float,
                    kin: Kinematics) -> MotionState:
        """Rebuild another robot's motion from its last state report, to predict it.

        Static (DONE) when it has no plan, is idle, blocked or faulty, or the
        report cannot be placed on the plan.
        """
        static = cls.idle(x, y, theta, t)
        if plan is None or not plan.waypoints or mode in (
                RobotMode.IDLE, RobotMode.BLOCKED, RobotMode.FAULT):
            return static
        route = Route.from_plan(plan)
        w0 = plan.waypoints[0]
        if waypoint_index == 0 and mode == RobotMode.MOVING and route.legs:
            first = route.legs[0]
            along = (x - first.x0) * math.cos(first.heading) + (y - first.y0) * math.sin(
                first.heading)
            across = -(x - first.x0) * math.sin(first.heading) + (y - first.y0) * math.cos(
                first.heading)
            if math.hypot(w0.x - x, w0.y - y) > 0.05 and (along < -0.05 or abs(across) > 0.05):
                # Still on its lead-in to the first waypoint.
                return cls.adopt(plan, replace(static, speed=speed), t, kin)
        k = next((i for i, leg in enumerate(route.legs)
                  if leg.end_index is not None and leg.end_index > waypoint_index), None)
        if k is None:
            return static
        leg = route.legs[k]
        s = leg.locate(x, y)
        base = replace(static, route=route, leg=k, waypoint_index=waypoint_index,
                       tasks_done=sum(1 for task in route.tasks
                                      if task.waypoint_index < waypoint_index))
        if s > SAME_PLACE:
            return replace(base, phase=Phase.RUN, speed=speed, t0=t, s0=s,
                           profile=leg.profile(s, leg.length - s, speed, kin))
        if mode == RobotMode.MOVING:
            return replace(base, phase=Phase.ROTATE, t0=t, theta0=theta)
        return replace(base, phase=Phase.HOLD)

    # -- derived ---------------------------------------------------------------------------

    @property
    def plan(self) -> Plan | None:
        return self.route.plan

    def mode(self) -> RobotMode:
        """The mode this motion alone implies (the agent core adds blocked and fault)."""
        if self.phase in (Phase.ROTATE, Phase.RUN):
            return RobotMode.MOVING
        if self.phase == Phase.HOLD:
            if self.visit and any(s.start <= self.t < s.end for s in self.visit.services):
                return RobotMode.SERVING
            return RobotMode.WAITING
        return RobotMode.IDLE

    def current_task(self) -> PlanTask | None:
        """The task the robot is serving or heading for (the first one not done)."""
        tasks = self.route.tasks
        return tasks[self.tasks_done] if self.tasks_done < len(tasks) else None

    @property
    def moving(self) -> bool:
        return self.phase in (Phase.ROTATE, Phase.RUN) and not (
            self.phase == Phase.RUN and self.profile is None)


def advance(state: MotionState, t: float, kin: Kinematics,
            gate: Gate = "go") -> tuple[MotionState, list[MotionEvent]]:
    """The state at fleet time `t` >= state.t, with the task events passed on the way."""
    events: list[MotionEvent] = []
    st = state
    if t <= st.t:
        return st, events
    for _ in range(10_000):  # bounded: each pass finishes a phase or returns
        if st.phase == Phase.DONE:
            return replace(st, t=t, speed=0.0), events
        if st.phase == Phase.HOLD:
            st = _emit_services(st, t, events)
            depart = st.route.legs[st.leg].depart_t if st.leg < len(st.route.legs) else -math.inf
            if st.visit is not None:
                depart = max(depart, st.visit.depart_t)
            if t < depart or gate != "go":
                return replace(st, t=t, speed=0.0,
                               waypoint_index=_holding_index(st, t)), events
            td = max(depart, st.t)
            wpi = st.visit.last_index if st.visit is not None else st.waypoint_index
            if st.leg >= len(st.route.legs):
                return replace(st, t=t, phase=Phase.DONE, waypoint_index=wpi, visit=None), events
            st = replace(st, t=td, phase=Phase.ROTATE, t0=td, theta0=st.theta,
                         waypoint_index=wpi, visit=None)
            continue
        leg = st.route.legs[st.leg]
        if st.phase == Phase.ROTATE:
            if gate != "go":
                return replace(st, t=t, t0=t, theta0=st.theta, speed=0.0), events
            dtheta = wrap_angle(leg.facing - st.theta0)
            t_end = st.t0 + rotation_time(dtheta, kin)
            if t < t_end:
                theta = st.theta0 + math.copysign(kin.rotation_rate * (t - st.t0), dtheta)
                return replace(st, t=t, theta=theta, speed=0.0), events
            st = replace(st, t=t_end, theta=leg.facing, phase=Phase.RUN, t0=t_end, s0=0.0,
                         profile=leg.profile(0.0, leg.length, 0.0, kin), braking=False)
            continue
        # RUN
        s_now, v_now = _run_position(st)
        if gate == "freeze":
            return replace(st, t=t, t0=t, s0=s_now, profile=None, speed=0.0,
                           braking=False), events
        if gate == "brake" and not st.braking and st.profile is not None:
            st = replace(st, t0=st.t, s0=s_now, braking=True,
                         profile=leg.profile(s_now, min(leg.length - s_now,
                                                        braking_distance(v_now, kin)), v_now, kin))
        elif gate == "brake" and st.profile is None:
            return replace(st, t=t, t0=t, speed=0.0), events
        elif gate == "go" and (st.braking or st.profile is None):
            st = replace(st, t0=st.t, s0=s_now, braking=False,
                         profile=leg.profile(s_now, leg.length - s_now, v_now, kin))
        assert st.profile is not None
        t_end = st.t0 + st.profile.duration
        if t < t_end:
            s, v = st.profile.at(t - st.t0)
            s += st.s0
            x, y, theta = leg.pose(s)
            return replace(st, t=t, x=x, y=y, theta=theta, speed=v,
                           waypoint_index=_passed(leg, s, st.waypoint_index)), events
        s_end = st.s0 + st.profile.length
        if st.braking and s_end < leg.length - SAME_PLACE:
            x, y, theta = leg.pose(s_end)
            return replace(st, t=t, x=x, y=y, theta=theta, speed=0.0, t0=t, s0=s_end,
                           profile=None,
                           waypoint_index=_passed(leg, s_end, st.waypoint_index)), events
        st = _arrive(st, leg, t_end, events)
    raise AssertionError("advance did not converge")  # pragma: no cover


def _holding_index(st: MotionState, t: float) -> int:
    """Waypoint index while standing at a stop: the last one whose `t` has come,
    short of the stop's final index (reached on leaving, after any late service)."""
    visit, plan = st.visit, st.plan
    if visit is None or plan is None:
        return st.waypoint_index
    wps = plan.waypoints
    best = st.waypoint_index
    for k in range(visit.first_index, visit.last_index):
        if wps[k].t <= t:
            best = max(best, k)
    return best


def _run_position(st: MotionState) -> tuple[float, float]:
    if st.profile is None:
        return st.s0, 0.0
    s, v = st.profile.at(st.t - st.t0)
    return st.s0 + s, v


def _passed(leg: Leg, s: float, current: int) -> int:
    best = current
    for index, at in leg.marks:
        if at <= s + SAME_PLACE:
            best = max(best, index)
    return best


def _arrive(st: MotionState, leg: Leg, t_arr: float, events: list[MotionEvent]) -> MotionState:
    x, y, theta = leg.pose(leg.length)
    st = replace(st, t=t_arr, x=x, y=y, theta=theta, speed=0.0, phase=Phase.HOLD,
                 leg=st.leg + 1, profile=None, braking=False, s0=0.0)
    if leg.end_index is None or st.plan is None:
        return st
    visit = st.route.visit(leg.end_index, t_arr, st.tasks_done)
    for svc in visit.services:
        events.append(MotionEvent("task_arrived", t_arr, st.route.tasks[svc.task]))
    return replace(st, waypoint_index=max(st.waypoint_index, leg.end_index), visit=visit)


def _emit_services(st: MotionState, t: float, events: list[MotionEvent]) -> MotionState:
    visit = st.visit
    if visit is None:
        return st
    emitted, done = visit.emitted, st.tasks_done
    while emitted < 2 * len(visit.services):
        svc = visit.services[emitted // 2]
        at = svc.start if emitted % 2 == 0 else svc.end
        if at > t:
            break
        kind = "task_started" if emitted % 2 == 0 else "task_done"
        events.append(MotionEvent(kind, at, st.route.tasks[svc.task]))
        if emitted % 2 == 1:
            done = max(done, svc.task + 1)
        emitted += 1
    if emitted == visit.emitted:
        return st
    return replace(st, visit=replace(visit, emitted=emitted), tasks_done=done)


def _still_until(st: MotionState, t: float) -> bool:
    """Whether the robot surely stands where it is until `t` (a fast path for prediction)."""
    if st.phase == Phase.DONE:
        return True
    if st.phase != Phase.HOLD:
        return False
    if st.leg >= len(st.route.legs):
        return True
    depart = st.route.legs[st.leg].depart_t
    if st.visit is not None:
        depart = max(depart, st.visit.depart_t)
    return depart > t


def predict(state: MotionState, times: list[float],
            kin: Kinematics) -> list[tuple[float, float, float]]:
    """Poses at each of `times` (ascending) if nothing stops the robot."""
    if times and _still_until(state, times[-1]):
        return [(state.x, state.y, state.theta)] * len(times)
    out: list[tuple[float, float, float]] = []
    st = state
    legs = st.route.legs
    for t in times:
        # Inside a rotation or an undisturbed run the pose is a formula; only phase
        # changes go through advance() (building states dominates the cost otherwise).
        if t >= st.t and st.phase == Phase.RUN and st.profile is not None and not st.braking \
                and t < st.t0 + st.profile.duration:
            leg = legs[st.leg]
            out.append(leg.pose(st.s0 + st.profile.at(t - st.t0)[0]))
            continue
        if t >= st.t and st.phase == Phase.ROTATE:
            dtheta = wrap_angle(legs[st.leg].facing - st.theta0)
            if t < st.t0 + rotation_time(dtheta, kin):
                out.append((st.x, st.y,
                            st.theta0 + math.copysign(kin.rotation_rate * (t - st.t0), dtheta)))
                continue
        if _still_until(st, t):
            out.append((st.x, st.y, st.theta))
            continue
        st, _ = advance(st, t, kin)
        out.append((st.x, st.y, st.theta))
    return out


__all__ = [
    "Gate", "Leg", "MotionEvent", "MotionState", "Phase", "Route", "RunProfile", "Service",
    "Visit", "advance", "predict", "scaled",
]
