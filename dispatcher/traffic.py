"""Traffic the reservations could not settle: deadlocks and robots parked in the way (pure).

The core feeds it the robots' blocked reports (`blocked`, `clear`) and asks, each
tick, what to do about the deadlocks they form (`resolve`), and, after each
planning run, about idle robots parked on another's new path (`make_way`). The
answer is `Moves`: task-less drives to send, robots to replan, lines to log. A
robot given such a drive is frozen (`yields`) until it ends: planning keeps its
plan as it is and gives it no task.

- A deadlock (`dispatcher.deadlock`) first gets a joint plan of its robots, with
  one idle robot near by free to step aside (`dispatcher.joint`).
- Failing that, one robot backs off to the nearest node off the others' way
  (`dispatcher.retreat`): a robot with nothing to do first, then the lowest right
  of way, never one that is serving.
- Robots blocked for `deadlock_s` under the moves given to break their deadlock
  (an agent refusing a move) are not left frozen until those end: the deadlock is
  broken again, by a back-off first when its last move was a joint plan.
- An idle robot parked where a mover is due within `yield_s` steps aside the
  same way, at once.
- A conflict the reservations left unresolved between two moving robots is kept
  (`expect`) while their plans stand, and gets a joint plan `AHEAD_S` before they
  would meet: they pass each other without first blocking for `deadlock_s`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from dispatcher.deadlock import Deadlock, WaitFor
from dispatcher.joint import Mover, joint_plan
from dispatcher.retreat import Peer, drivable, retreat, turns
from dispatcher.scheduler import PlanningOutcome
from dispatcher.tracks import AHEAD_WAYPOINTS, RobotTrack, ahead, busy, goal_ahead, goal_past
from planner.footprint import PoseT, swept
from planner.motion import SAME_POINT, TimedPoint
from planner.problem import RoadmapLike
from planner.reservations import Unresolved
from schemas.config import FleetConfig
from schemas.robot import RobotMode

RETREAT_MARGIN_M = 0.2  # a backed-off robot's clearance from the others, on top of radii
RETREAT_PEERS = 8  # robots of a deadlock a backing-off robot keeps clear of (the nearest)
JOINT_NEAR_M = 3.0  # idle robots this near a jammed one may be moved by its joint plan
JOINT_IDLE = 1  # at most this many: the joint search branches per robot
REPEAT_WINDOW_S = 60.0  # a deadlock of the same robots within this is the same one again
MAX_YIELD_FACTOR = 4  # a repeated back-off yields twice as long each time, up to this
# A conflict ahead gets its joint plan this many fleet s before it: near enough that the
# search area (dispatcher.joint.AREA_M around starts and goals) spans both robots' way
# to it, far enough that neither has stopped for the other yet (agents look 2 s ahead).
AHEAD_S = 4.0
PAST_M = 1.5  # each robot's goal: this far on along its plan past the conflict
NEAR_M = 1.5  # a plan passing farther than this from the conflict point is not in it
SWEEP_POSES = 16  # poses of a robot's move a joint plan's first moves are checked against


@dataclass
class Moves:
    """What traffic handling asks of the core."""

    plans: list[tuple[str, list[TimedPoint]]] = field(default_factory=list)
    """Task-less drives to send, by robot."""
    replan: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class Ahead:
    """A conflict the last planning run left unresolved, under the plans it sent."""

    conflict: Unresolved
    revisions: tuple[int, int]
    """The two robots' plan revisions then: a newer plan makes it stale."""


class Traffic:
    """The wait-for graph, who yields until when, and the moves that break jams."""

    def __init__(self, config: FleetConfig, roadmap: RoadmapLike, stats: dict[str, int],
                 lead_s: float) -> None:
        self.config = config
        self.roadmap = roadmap
        self.stats = stats  # the core's counters, updated in place
        self.lead_s = lead_s  # fleet s until a plan sent now reaches its robot
        self.waitfor = WaitFor()
        self.yielding: dict[str, float] = {}  # robot -> fleet time it yields until
        self.seen: dict[tuple[str, ...], float] = {}  # unresolved deadlocks: when last told
        # Back-offs per set of robots: how often lately, and when last.
        self.backoffs: dict[frozenset[str], tuple[int, float]] = {}
        self.joints: dict[frozenset[str], float] = {}  # joint plans per set: when last
        self.given: dict[str, float] = {}  # robot -> when its yield began
        self.ahead: dict[tuple[str, str], Ahead] = {}  # conflicts ahead, by robot pair
        for key in ("deadlocks_resolved", "deadlocks_unresolved", "joint_plans",
                    "joint_plans_ahead", "made_way"):
            stats.setdefault(key, 0)

    def yields(self, robot_id: str, now: float) -> bool:
        """The robot drives a back-off or joint plan: planning keeps it as it is."""
        return self.yielding.get(robot_id, -math.inf) > now

    def blocked(self, robot: str, by: str, t: float, x: float, y: float) -> None:
        self.waitfor.blocked(robot, by, t, x, y)

    def clear(self, robot: str) -> None:
        self.waitfor.clear(robot)

    def resolve(self, robots: Mapping[str, RobotTrack], now: float) -> Moves:
        """End the yields that are over, then break each deadlock of the wait-for graph."""
        cfg = self.config.dispatcher
        moves = Moves()
        for rid, until in list(self.yielding.items()):
            if now >= until:
                del self.yielding[rid]
                moves.replan.append(rid)  # back to its work
        self.seen = {k: t for k, t in self.seen.items() if now - t < cfg.yield_s}
        self.backoffs = {k: v for k, v in self.backoffs.items()
                         if now - v[1] < REPEAT_WINDOW_S}
        self.joints = {k: t for k, t in self.joints.items() if now - t < REPEAT_WINDOW_S}
        for d in self.waitfor.deadlocks(now, cfg.deadlock_s):
            if any(self.yields(r, now) for r in d.robots):
                if not self._failed(d, now):
                    continue  # being broken already
                for r in d.robots:  # blocked under the moves that were to break it
                    self.yielding.pop(r, None)
                moves.notes.append(f"deadlock: {d.describe()}: its robots are blocked "
                                   f"under the moves given to break it; trying again")
            tracks = [robots[r] for r in d.robots if robots[r].alive]
            joint, who = self._break(d, tracks, robots, now, moves)
            for r in d.robots:
                self.waitfor.clear(r)
                moves.replan.append(r)
            if joint is not None:
                self.stats["deadlocks_resolved"] += 1
                self.stats["joint_plans"] += 1
                moves.notes.append(f"deadlock: {d.describe()}; joint plan for {joint}")
            elif who is not None:
                self.stats["deadlocks_resolved"] += 1
                moves.notes.append(f"deadlock: {d.describe()}; {who} backs off")
            elif now - self.seen.get(d.robots, -math.inf) >= cfg.yield_s:
                self.seen[d.robots] = now
                self.stats["deadlocks_unresolved"] += 1
                moves.notes.append(f"deadlock: {d.describe()}; no robot of it can back off")
        self._before_they_meet(robots, now, moves)
        return moves

    def _failed(self, d: Deadlock, now: float) -> bool:
        """The deadlock's robots have been blocked for `deadlock_s` since its yielding
        robots were given their moves: a joint plan or back-off that does not work (its
        robots would otherwise stay frozen until it ends)."""
        given = max(self.given.get(r, -math.inf) for r in d.robots if self.yields(r, now))
        return d.since >= given and now - d.since >= self.config.dispatcher.deadlock_s

    def _break(self, d: Deadlock, tracks: Sequence[RobotTrack],
               robots: Mapping[str, RobotTrack], now: float, moves: Moves
               ) -> tuple[str | None, str | None]:
        """A joint plan for the deadlock, else a back-off: (what the joint plan was for,
        who backs off), at most one set. After a joint plan for the same robots within
        `REPEAT_WINDOW_S` the back-off goes first: they met again (seen: one pair given
        three joint plans in a row at one spot, each failing the same way)."""
        key = frozenset(d.robots)
        if key in self.joints and self.joints[key] > self.backoffs.get(key, (0, -math.inf))[1]:
            who = self._back_off(d, robots, now, moves)
            if who is not None:
                return None, who
        joint = self._joint(tracks, [goal_ahead(t) for t in tracks], robots, now, moves)
        if joint is not None:
            self.joints[key] = now
            return joint, None
        return None, self._back_off(d, robots, now, moves)

    def expect(self, robots: Mapping[str, RobotTrack], outcome: PlanningOutcome) -> None:
        """Keep the conflicts between moving robots that a planning run left unresolved,
        under the plans just sent (robots parked in the way are `make_way`'s). A run does
        not check two robots whose plans it left as they were (`RobotPath.settled`), so
        what was kept for such a pair stays (`_before_they_meet` drops it once either
        robot has a newer plan)."""
        for u in outcome.unresolved:
            a, b = robots.get(u.robot_id), robots.get(u.other)
            if u.parked or a is None or b is None or a.plan is None or b.plan is None:
                continue
            self.ahead[(u.robot_id, u.other)] = Ahead(u, (a.plan.revision, b.plan.revision))

    def _before_they_meet(self, robots: Mapping[str, RobotTrack], now: float,
                          moves: Moves) -> None:
        """A joint plan for each kept conflict now `AHEAD_S` away, while its robots still
        drive the plans it was found in; tried once (failing that, the robots block and
        the deadlock handling takes over)."""
        for pair, ah in list(self.ahead.items()):
            u = ah.conflict
            tracks = [robots[r] for r in pair]
            if any(t.plan is None or t.plan.revision != rev
                   for t, rev in zip(tracks, ah.revisions, strict=True)) \
                    or now > u.t + self.config.dispatcher.deadlock_s:
                del self.ahead[pair]  # replanned since, or long past
                continue
            if u.t - now > AHEAD_S:
                continue
            del self.ahead[pair]
            if any(self.yields(t.robot_id, now) or not t.alive for t in tracks):
                continue
            goals = [goal_past(t, (u.x, u.y), PAST_M, NEAR_M) for t in tracks]
            if any(g is None for g in goals):
                continue
            joint = self._joint(tracks, [g for g in goals if g is not None], robots, now,
                                moves)
            if joint is not None:
                self.stats["joint_plans_ahead"] += 1
                for t in tracks:
                    self.waitfor.clear(t.robot_id)
                    moves.replan.append(t.robot_id)  # its tasks: planned around it
                moves.notes.append(f"conflict ahead: {u.robot_id} vs {u.other} at "
                                   f"({u.x:.1f}, {u.y:.1f}) in {u.t - now:.1f} s; joint "
                                   f"plan for {joint}")

    def make_way(self, robots: Mapping[str, RobotTrack], outcome: PlanningOutcome,
                 now: float) -> Moves:
        """Move each idle robot the reservations found parked on another's new path, when
        the mover gets there within `yield_s` (the time it stays aside).

        Waiting behind it would never end (it stands there for good), and the wait-for
        graph would see it only once the robot behind had been stuck for `deadlock_s`."""
        moves = Moves()
        for u in outcome.unresolved:
            mover, idle = robots.get(u.robot_id), robots.get(u.other)
            ro = outcome.robots.get(u.robot_id)
            if mover is None or idle is None or ro is None or not idle.alive \
                    or busy(idle) or self.yields(idle.robot_id, now) or not u.parked:
                continue
            if u.t - now > self.config.dispatcher.yield_s:
                # It would be back before the mover came (seen: one robot sent aside four
                # times for a mover a minute away); a later run moves it in time.
                continue
            # Where it drives until it meets the idle robot, and on for as far again as a
            # backing-off robot keeps clear of.
            met = next((i for i, w in enumerate(ro.waypoints) if w.t > u.t), len(ro.waypoints))
            path = tuple((w.x, w.y) for w in ro.waypoints[:met + AHEAD_WAYPOINTS])
            peer = Peer(mover.config.footprint, (mover.pose.x, mover.pose.y, mover.pose.theta),
                        path)
            if self._step_aside(idle, [mover], [peer], now, moves):
                self.stats["made_way"] += 1
                moves.notes.append(f"{u.other} is parked in {u.robot_id}'s way at "
                                   f"({u.x:.1f}, {u.y:.1f}): it moves aside")
        return moves

    def _joint(self, tracks: Sequence[RobotTrack], goals: Sequence[tuple[float, float]],
               robots: Mapping[str, RobotTrack], now: float, moves: Moves) -> str | None:
        """Plan `tracks` to `goals` together, with an idle robot near them free to step
        aside; each keeps its joint plan, frozen, to its end. What the plan was for
        ("r1, r2 (+r5) in 6 steps of 3.5 s"), or None."""
        if len(tracks) < 2 or any(t.state is None or t.state.mode == RobotMode.SERVING
                                  for t in tracks):
            return None
        near = [o for o in robots.values() if o.alive and o not in tracks
                and o.state is not None and min(math.hypot(o.pose.x - t.pose.x,
                                                           o.pose.y - t.pose.y)
                                                for t in tracks) <= JOINT_NEAR_M]
        idle = [o for o in near if not busy(o) and not self.yields(o.robot_id, now)
                and o.state is not None and o.state.mode == RobotMode.IDLE][:JOINT_IDLE]
        movers = [_mover(t, g) for t, g in zip(tracks, goals, strict=True)]
        movers += [_mover(o, (o.pose.x, o.pose.y)) for o in idle]
        obstacles = [(o.pose.x, o.pose.y, o.config.footprint.bounding_radius)
                     for o in near if o not in idle]
        start = now + self.lead_s
        jp = joint_plan(self.roadmap, movers, obstacles, start, RETREAT_MARGIN_M)
        if jp is None or not self._first_moves_drivable([*tracks, *idle], jp.paths):
            return None
        for m in movers:
            moves.plans.append((m.robot_id, jp.paths[m.robot_id]))
            self.yielding[m.robot_id] = jp.ends
            self.given[m.robot_id] = now
        extra = f" (+{', '.join(o.robot_id for o in idle)})" if idle else ""
        return (f"{', '.join(t.robot_id for t in tracks)}{extra} in {jp.steps} steps of "
                f"{jp.step_s:.1f} s")

    def _first_moves_drivable(self, tracks: Sequence[RobotTrack],
                              paths: Mapping[str, Sequence[TimedPoint]]) -> bool:
        """Each robot's agent will drive its first move, with each other robot anywhere on
        what it drives meanwhile: a plan whose first move the agent refuses (a turn in
        place into a neighbour) leaves the robots blocked, frozen, until the plan ends
        (seen in benchmarks/dense.py, seed 77: two robots 0.71 m apart, each to turn in
        place first, blocked for the whole 32 fleet s plan, three times). Conservative:
        the agents compare poses at equal times, this every pose against every other."""
        margin = self.config.agent.safety_margin_m
        for t in tracks:
            first = _first_move(paths[t.robot_id])
            if len(first) < 2:
                continue  # it stands
            dep, arr = first[-2].t, first[-1].t
            peers = [Peer(o.config.footprint, q) for o in tracks if o is not t
                     for q in _meanwhile(o, paths[o.robot_id], dep, arr)]
            if not drivable((t.pose.x, t.pose.y, t.pose.theta), first, t.config.footprint,
                            peers, margin):
                return False
        return True

    def _back_off(self, d: Deadlock, robots: Mapping[str, RobotTrack], now: float,
                  moves: Moves) -> str | None:
        """Send one robot of `d` to a free node off the others' way; its id, or None.

        Robots with nothing to do go first (one parked in the way), then the lowest right
        of way. A robot serving a task is never moved. Its plan carries no task: its
        tasks go back to the planner, which may give them to it again from where it is."""
        tracks = [robots[r] for r in d.robots if robots[r].alive]
        order = sorted(tracks, key=lambda t: (busy(t), t.config.priority, t.robot_id))
        # The same robots jammed again soon after a back-off: the one that backed off came
        # back into the same spot (seen: r2 backing off for r1 49 times). Another robot
        # goes this time, and it stays away longer.
        key = frozenset(d.robots)
        repeats = self.backoffs.get(key, (0, 0.0))[0]
        if order:
            k = repeats % len(order)
            order = order[k:] + order[:k]
        hold = self.config.dispatcher.yield_s * min(2 ** repeats, MAX_YIELD_FACTOR)
        for t in order:
            # The nearest few: a cycle of many robots must not make one search cost many.
            others = sorted((o for o in tracks if o is not t),
                            key=lambda o: math.hypot(o.pose.x - t.pose.x,
                                                     o.pose.y - t.pose.y))[:RETREAT_PEERS]
            peers = [Peer(o.config.footprint, (o.pose.x, o.pose.y, o.pose.theta),
                          tuple(ahead(o))) for o in others]
            if others and self._step_aside(t, others, peers, now, moves, hold):
                self.backoffs[key] = (repeats + 1, now)
                return t.robot_id
        return None

    def _step_aside(self, t: RobotTrack, others: Sequence[RobotTrack], peers: Sequence[Peer],
                    now: float, moves: Moves, hold: float | None = None) -> bool:
        """Send `t` to the nearest node clear of `peers` and keep it there for `hold`
        (`yield_s` by default); False when it is serving or has no such retreat."""
        hold = self.config.dispatcher.yield_s if hold is None else hold
        st = t.state
        if st is None or st.mode == RobotMode.SERVING:
            return False
        clearance = t.config.footprint.bounding_radius + RETREAT_MARGIN_M + max(
            o.config.footprint.bounding_radius for o in others)
        path = retreat(self.roadmap, (st.pose.x, st.pose.y, st.pose.theta), now,
                       t.config.kinematics, t.config.footprint, peers, clearance,
                       self.config.agent.safety_margin_m, hold)
        if path is None:
            return False
        moves.plans.append((t.robot_id, path))
        self.yielding[t.robot_id] = now + hold
        self.given[t.robot_id] = now
        return True


def _first_move(path: Sequence[TimedPoint]) -> list[TimedPoint]:
    """`path` up to the first point it drives to (all of it if it never moves)."""
    x, y = path[0].x, path[0].y
    k = next((i for i, p in enumerate(path) if math.hypot(p.x - x, p.y - y) > SAME_POINT),
             len(path) - 1)
    return list(path[:max(k, 1) + 1])


def _meanwhile(t: RobotTrack, path: Sequence[TimedPoint], dep: float, arr: float
               ) -> list[PoseT]:
    """The poses robot `t` passes driving `path` from fleet time `dep` to `arr` (from
    the point it last reached by `dep`), at most `SWEEP_POSES` of them."""
    k = max((i for i, p in enumerate(path) if p.t <= dep), default=0)
    here = (t.pose.x, t.pose.y, t.pose.theta) if k == 0 else \
        (path[k].x, path[k].y, path[k].theta)
    upto = next((i for i, p in enumerate(path) if p.t >= arr), len(path) - 1)
    corners = turns(here, path[k:upto + 1])
    poses = [corners[0], *(q for a, b in zip(corners, corners[1:], strict=False)
                           for q in swept(a, b))]
    step = max(1, math.ceil(len(poses) / SWEEP_POSES))
    return [*poses[::step], poses[-1]]


def _mover(t: RobotTrack, goal: tuple[float, float]) -> Mover:
    return Mover(t.robot_id, (t.pose.x, t.pose.y, t.pose.theta), goal, t.config.kinematics,
                 t.config.footprint.bounding_radius)


__all__ = ["Ahead", "Moves", "Traffic"]
