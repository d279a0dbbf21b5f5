"""Traffic deadlocks: the wait-for graph finds them; one robot backs off; it is counted."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dispatcher.core import Notice, RobotEventReceived, RobotStateReceived, Tick, commands_of
from dispatcher.deadlock import Deadlock, WaitFor
from dispatcher.retreat import Peer, drivable, retreat
from dispatcher.traffic import AHEAD_S, Moves
from planner.motion import TimedPoint
from planner.reservations import positions
from schemas.robot import Conflict, EventKind, Plan, Pose2D, RobotEvent, RobotMode, RobotState
from tests.dispatcher.harness import Harness, fast_fleet, warehouse_roadmap


def test_a_cycle_is_a_deadlock_at_once_and_reported_once() -> None:
    w = WaitFor()
    w.blocked("r2", "r1", 5.0, 1.0, 2.0)
    w.blocked("r1", "r2", 6.0, 1.0, 2.0)
    w.blocked("r3", "r1", 6.0, 3.0, 3.0)  # behind the cycle, not in it, not stuck yet
    [d] = w.deadlocks(6.0, stuck_s=8.0)
    assert (d.robots, d.kind, d.since) == (("r1", "r2"), "cycle", 6.0)
    assert "r1 -> r2" in d.describe()


def test_three_robots_around_a_crossing_are_one_cycle() -> None:
    w = WaitFor()
    for a, b in (("r1", "r2"), ("r2", "r3"), ("r3", "r1")):
        w.blocked(a, b, 0.0, 0.0, 0.0)
    assert [d.robots for d in w.deadlocks(0.0, 8.0)] == [("r1", "r2", "r3")]


def test_a_robot_stuck_behind_another_for_too_long_is_a_deadlock() -> None:
    """The wait counts from the first report naming that blocker, not the latest."""
    w = WaitFor()
    w.blocked("r1", "r2", 0.0, 0.0, 0.0)
    w.blocked("r1", "r2", 5.0, 0.0, 0.0)
    assert w.deadlocks(7.9, 8.0) == []
    [d] = w.deadlocks(8.0, 8.0)
    assert (d.robots, d.kind, d.since) == (("r1", "r2"), "stuck", 0.0)
    w.blocked("r1", "r3", 8.5, 0.0, 0.0)  # another blocker: the wait starts again
    assert w.deadlocks(9.0, 8.0) == []
    w.clear("r1")
    assert w.edges == {}


def test_retreat_goes_to_the_nearest_node_clear_of_the_others() -> None:
    """Back off as little as possible: to the nearest node at least `clearance` from where
    the other robot is and will drive, never through it; then hold."""
    rm = warehouse_roadmap(2)
    x, y = (float(v) for v in rm.positions[rm.station_node("s01")])
    fp = fast_fleet(2).robots[0].footprint
    kin = fast_fleet(2).robots[0].kinematics
    ahead = tuple((x + 1.0 - 0.5 * k, y) for k in range(6))  # it drives through us
    peer = Peer(fp, (x + 1.0, y, math.pi), ahead)
    path = retreat(rm, (x, y, 0.0), 10.0, kin, fp, [peer], 0.9, 0.05, 4.0)
    assert path is not None
    end = path[-1]
    assert min(math.hypot(end.x - px, end.y - py) for px, py in [peer.pose[:2], *ahead]) >= 0.9
    assert end.t - path[-2].t == 4.0 and path[0].t == 10.0
    far = Peer(fp, (x + 5.0, y, 0.0))
    assert retreat(rm, (x, y, 0.0), 10.0, kin, fp, [far], 0.9, 0.05, 4.0) is None  # clear


def test_a_path_the_agent_would_refuse_is_no_retreat() -> None:
    """The agent's safety rule, mirrored: turning in place into a peer's footprint (grown
    by the margin) is refused; driving straight away from it, or turning far from it, is
    not."""
    fp = fast_fleet(2).robots[0].footprint  # 0.6 x 0.4 m
    peer = Peer(fp, (0.0, 0.5, 0.0))  # side by side, 0.1 m apart: fine until one turns

    def pts(*xy: tuple[float, float]) -> list[TimedPoint]:
        return [TimedPoint(px, py, 0.0, float(i)) for i, (px, py) in enumerate(xy)]

    assert not drivable((0.0, 0.0, 0.0), pts((0.0, 0.0), (0.0, -2.0)), fp, [peer], 0.05)
    assert drivable((0.0, 0.0, 0.0), pts((0.0, 0.0), (2.0, 0.0), (2.0, -2.0)), fp, [peer],
                    0.05)
    jammed = Peer(fp, (0.0, 0.42, 0.0))  # already within the margin
    assert drivable((0.0, 0.0, -math.pi / 2), pts((0.0, 0.0), (0.0, -2.0)), fp, [jammed], 0.05)


def _blocked(h: Harness, rid: str, by: str) -> None:
    pose = h.core.robots[rid].pose
    st = RobotState(stamp=h.now, robot_id=rid, pose=pose, speed=0.0, mode=RobotMode.BLOCKED)
    h.feed(RobotStateReceived(h.now, rid, st.to_bytes()))
    e = RobotEvent(stamp=h.now, robot_id=rid, kind=EventKind.REPLAN_REQUESTED,
                   conflict=Conflict(robots=[rid, by], x=pose.x, y=pose.y, t=h.now))
    h.feed(RobotEventReceived(h.now, rid, e.to_bytes()))


def _place(h: Harness, rid: str, x: float, y: float) -> None:
    st = RobotState(stamp=h.now, robot_id=rid, pose=Pose2D(x=x, y=y), speed=0.0,
                    mode=RobotMode.IDLE)
    h.feed(RobotStateReceived(h.now, rid, st.to_bytes()))


def test_two_robots_head_on_one_backs_off_and_yields() -> None:
    """r1 and r2 face each other, each blocked by the other: at the next tick one of them
    (the lower right of way, r1) gets a plan to a free node and holds there; planning
    keeps that plan as it is for `yield_s` (frozen), then plans r1 again; the deadlock is
    counted and logged."""
    h = Harness.make(fast_fleet(2))
    h.all_alive()
    rm = h.core.roadmap
    x, y = (float(v) for v in rm.positions[rm.station_node("s01")])
    _place(h, "r1", x, y)
    _place(h, "r2", x + 0.8, y)  # 0.2 m apart, nose to nose: room to turn, not to pass
    _blocked(h, "r1", "r2")
    _blocked(h, "r2", "r1")
    n = len(h.plans)
    cmds = h.feed(Tick(h.now))
    notes = [c.text for c in commands_of(Notice, cmds)]
    assert len(notes) == 1 and "cycle of r1 -> r2" in notes[0] and "r1 backs off" in notes[0]
    r1_plans = [p for p in h.plans[n:] if p.robot_id == "r1"]
    assert len(r1_plans) == 1  # the planning run that followed kept it
    end = r1_plans[0].waypoints[-1]
    assert math.hypot(end.x - (x + 0.8), end.y - y) >= 0.9 and r1_plans[0].tasks == []
    assert h.core.fleet_status(h.now).deadlocks_resolved == 1
    req = h.core.planning_request(h.now)
    assert req is not None
    assert {v.robot_id: v.frozen for v in req.robots} == {"r1": True, "r2": False}
    h.tick(h.core.config.dispatcher.yield_s)
    assert not h.core.traffic.yielding and h.last_plan("r1") is not r1_plans[0]  # planned again


def test_a_deadlock_nobody_can_back_off_from_is_counted_not_repeated() -> None:
    """Both robots serving (never moved): counted once per `yield_s`, logged, and both
    replanned (nobody backs off)."""
    h = Harness.make(fast_fleet(2))
    h.all_alive()
    for rid in ("r1", "r2"):
        h.feed(RobotStateReceived(h.now, rid, RobotState(
            stamp=h.now, robot_id=rid, pose=h.core.robots[rid].pose, speed=0.0,
            mode=RobotMode.SERVING).to_bytes()))
    h.core.traffic.waitfor.blocked("r1", "r2", h.now, 0.0, 0.0)
    h.core.traffic.waitfor.blocked("r2", "r1", h.now, 0.0, 0.0)
    notes = commands_of(Notice, h.feed(Tick(h.now)))
    assert len(notes) == 1 and "no robot of it can back off" in notes[0].text
    h.core.traffic.waitfor.blocked("r1", "r2", h.now, 0.0, 0.0)
    h.core.traffic.waitfor.blocked("r2", "r1", h.now, 0.0, 0.0)
    assert commands_of(Notice, h.feed(Tick(h.now + 1.0))) == []
    assert h.core.stats["deadlocks_unresolved"] == 1 and not h.core.traffic.yielding


def test_a_robot_nose_to_nose_backs_out_rear_first() -> None:
    """Jammed 0.1 m nose to nose in a straight stretch, the robot cannot turn in place
    (its corners would sweep into the peer), but it can back straight out: the retreat
    drives rear first (`reverse`), body heading unchanged, and the agent's rule allows it."""
    rm = warehouse_roadmap(2)
    x, y = (float(v) for v in rm.positions[rm.station_node("s01")])
    fp = fast_fleet(2).robots[0].footprint  # 0.6 x 0.4 m
    kin = fast_fleet(2).robots[0].kinematics
    ahead = tuple((x + 0.7 - 0.5 * k, y) for k in range(4))  # it drives on through us
    peer = Peer(fp, (x + 0.7, y, math.pi), ahead)
    path = retreat(rm, (x, y, 0.0), 0.0, kin, fp, [peer], 0.9, 0.05, 4.0)
    assert path is not None
    moves = [(u, v) for u, v in zip(path, path[1:], strict=False)
             if math.hypot(v.x - u.x, v.y - u.y) > 1e-6]
    assert moves and moves[0][1].reverse and moves[0][1].theta == 0.0
    assert moves[0][1].x < x  # backwards, away from the peer
    assert path[1].t - path[0].t < 2.0  # no half turn first (pi / rotation rate)


def _head_on_jammed() -> tuple[Harness, float]:
    """r1 and r2 driving head-on along the docks' row to each other's dock, met half way
    1 m apart and blocking each other: (harness, the x they met around)."""
    cfg = fast_fleet(2)
    robots = [cfg.robots[0].model_copy(update={"park": "dock3"}),
              cfg.robots[1].model_copy(update={"start": "dock3", "park": "dock1"})]
    h = Harness.make(cfg.model_copy(update={"robots": robots}))
    rm = h.core.roadmap
    (x1, y1), (x3, _) = rm.station_xy("dock1"), rm.station_xy("dock3")
    h.all_alive()
    h.tick(0.1)
    mid = (x1 + x3) / 2
    for rid, x in (("r1", mid - 0.5), ("r2", mid + 0.5)):  # met half way, 1 m apart
        plan = h.last_plan(rid)
        at = min(range(len(plan.waypoints)), key=lambda i: abs(plan.waypoints[i].x - x))
        h.state(rid, x, y1, revision=plan.revision, index=at, mode=RobotMode.BLOCKED)
    _blocked(h, "r1", "r2")
    _blocked(h, "r2", "r1")
    return h, mid


def test_two_robots_head_on_with_plans_get_a_joint_plan() -> None:
    """r1 and r2 drive head-on along the docks' row to each other's dock and block each
    other: the deadlock is solved by one joint plan (both robots, no tasks, frozen until
    it ends), counted and logged, not by one robot backing off."""
    h, mid = _head_on_jammed()
    n = len(h.plans)
    notes = [c.text for c in commands_of(Notice, h.feed(Tick(h.now)))]
    assert len(notes) == 1 and "joint plan for r1, r2" in notes[0], notes
    joint = {p.robot_id: p for p in h.plans[n:]}
    assert set(joint) == {"r1", "r2"} and all(p.tasks == [] for p in joint.values())
    ends = {p.waypoints[-1].t for p in joint.values()}
    (end,) = ends
    assert h.core.traffic.yielding == {"r1": end, "r2": end}
    assert h.core.stats["joint_plans"] == 1
    assert h.core.fleet_status(h.now).deadlocks_resolved == 1
    # Each ends nearer its own park than it started: they got past each other.
    r1_end, r2_end = joint["r1"].waypoints[-1], joint["r2"].waypoints[-1]
    assert r1_end.x > mid + 0.5 and r2_end.x < mid - 0.5


def test_robots_jammed_side_by_side_one_backs_out_past_the_other() -> None:
    """Seen in benchmarks/dense.py (seed 18): two robots side by side, 0.5 m apart (0.1 m
    between their sides), both facing the same way, each blocking the other's turn, for
    118 fleet s. Neither could turn, and every node behind was "through" the other's
    disc. One drives straight out past the other instead, along its heading: no turn,
    its body parallel to the other's."""
    rm = warehouse_roadmap(2)
    fp = fast_fleet(2).robots[0].footprint  # 0.6 x 0.4 m
    kin = fast_fleet(2).robots[0].kinematics
    me, other = (10.25, 7.25, -math.pi / 2), (9.75, 7.25, -math.pi / 2)
    assert rm.nearest_node(*me[:2]) != rm.nearest_node(*other[:2])
    ahead = tuple((9.75 + 0.5 * k, 7.25) for k in range(1, 5))  # it turns east across us
    path = retreat(rm, me, 0.0, kin, fp, [Peer(fp, other, ahead)], 0.92, 0.05, 4.0)
    assert path is not None
    first = next(p for p in path[1:] if math.hypot(p.x - me[0], p.y - me[1]) > 1e-6)
    assert first.x == me[0] and first.theta == me[2] and path[1].t - path[0].t < 1.5


def test_the_same_jam_again_soon_another_robot_backs_off_for_longer() -> None:
    """A back-off that only lets the same robots jam again (the one that went came back
    into the same spot: seen in the eight-robot scenario, r2 backing off for r1 49 times)
    is not repeated as it was: the next robot in line goes if it can (here r2 has no
    retreat clear of r1's, so r1 goes again), and it stays away twice as long. (The
    back-off alone, as when no joint plan exists.)"""
    h = Harness.make(fast_fleet(2))
    h.all_alive()
    rm = h.core.roadmap
    x, y = (float(v) for v in rm.positions[rm.station_node("s01")])
    yield_s = h.core.config.dispatcher.yield_s
    traffic = h.core.traffic
    whom = []
    for _ in range(2):
        _place(h, "r1", x, y)
        _place(h, "r2", x + 0.8, y)
        d = Deadlock(("r1", "r2"), "cycle", h.now, x, y)
        who = traffic._back_off(d, h.core.robots, h.now, Moves())
        assert who is not None
        whom.append((who, traffic.yielding[who] - h.now))
        h.now += whom[-1][1]  # its yield ends; it comes back
    assert whom == [("r1", yield_s), ("r1", 2 * yield_s)]
    assert traffic.backoffs[frozenset({"r1", "r2"})][0] == 2


def _where(plan: Plan, t: float) -> tuple[float, float, int]:
    """(x, y, waypoint reached) of a robot driving `plan` on time at fleet time `t`."""
    wps = [TimedPoint(w.x, w.y, w.theta, w.t) for w in plan.waypoints]
    x, y = positions(wps, np.asarray([t]), KIN)[0]
    return float(x), float(y), max(i for i, w in enumerate(wps) if w.t <= t)


KIN = fast_fleet(2).robots[0].kinematics


def test_a_conflict_the_reservations_leave_gets_a_joint_plan_before_the_robots_meet() -> None:
    """r1 drives to r2's dock while r2 drives to r1's, head-on: no hold solves it, so
    the planning run leaves it unresolved. It is kept under the plans sent, and
    `AHEAD_S` before the two would meet, while both still drive, they get one joint
    plan: nobody blocked, no deadlock counted; their centres stay apart."""
    cfg = fast_fleet(2)
    robots = [cfg.robots[0].model_copy(update={"park": "dock3"}),
              cfg.robots[1].model_copy(update={"start": "dock3", "park": "dock1"})]
    h = Harness.make(cfg.model_copy(update={"robots": robots}))
    h.all_alive()
    h.tick(0.1)
    (ah,) = h.core.traffic.ahead.values()
    assert set(ah.conflict.robot_id + ah.conflict.other) == set("r1r2")
    plans = {rid: h.last_plan(rid) for rid in ("r1", "r2")}
    t_meet = ah.conflict.t
    n = len(h.plans)
    h.now = t_meet - AHEAD_S - 0.5  # not yet
    for rid, p in plans.items():
        h.state(rid, *_where(p, h.now)[:2], revision=p.revision, index=_where(p, h.now)[2],
                mode=RobotMode.MOVING)
    assert not [c for c in commands_of(Notice, h.feed(Tick(h.now)))]
    h.now += 0.5
    notes = [c.text for c in commands_of(Notice, h.feed(Tick(h.now)))]
    assert len(notes) == 1 and "conflict ahead" in notes[0] and "joint plan" in notes[0], notes
    joint = {p.robot_id: p for p in h.plans[n:] if not p.tasks}
    assert set(joint) == {"r1", "r2"}
    assert h.core.stats["joint_plans_ahead"] == 1 and not h.core.traffic.ahead
    assert h.core.fleet_status(h.now).deadlocks_resolved == 0
    end = max(p.waypoints[-1].t for p in joint.values())
    times = np.arange(h.now, end, 0.05)
    xy = [positions([TimedPoint(w.x, w.y, w.theta, w.t) for w in p.waypoints], times, KIN)
          for p in joint.values()]
    radius = robots[0].footprint.bounding_radius
    assert float(np.min(np.hypot(*(xy[0] - xy[1]).T))) >= 2 * radius
    # They got past each other: r1 ends east of where r2 began, and r2 west of r1.
    assert joint["r1"].waypoints[-1].x > joint["r2"].waypoints[-1].x



def test_a_robot_stopped_on_an_edge_towards_another_backs_out_along_it() -> None:
    """Seen in benchmarks/dense.py (seed 85): r3 stopped part way along a diagonal edge,
    0.74 m from r1, which had stopped mid-turn. The nearest node of each lay towards the
    other, every back-off began by driving there, the agents would drive none, and the
    pair stood blocked for 50 fleet s. r3 backs out rear first, along its edge, to the
    node behind it; r1 need not move."""
    rm = warehouse_roadmap(2)
    fp = fast_fleet(2).robots[0].footprint
    kin = fast_fleet(2).robots[0].kinematics
    r3, r1 = (10.05, 8.55, math.pi / 4), (10.26, 9.26, 2.03)
    ahead = rm.positions[rm.nearest_node(*r3[:2])]
    assert math.hypot(ahead[0] - r1[0], ahead[1] - r1[1]) < math.hypot(r3[0] - r1[0],
                                                                        r3[1] - r1[1])
    path = retreat(rm, r3, 0.0, kin, fp, [Peer(fp, r1)], 0.92, 0.05, 4.0)
    assert path is not None
    first = next(p for p in path[1:] if math.hypot(p.x - r3[0], p.y - r3[1]) > 1e-6)
    assert (first.x, first.y, first.reverse) == (9.75, 8.25, True)
    assert first.theta == pytest.approx(r3[2])  # no turn: straight back along the edge


def _track_at(h: Harness, rid: str, x: float, y: float, theta: float) -> None:
    st = RobotState(stamp=h.now, robot_id=rid, pose=Pose2D(x=x, y=y, theta=theta),
                    speed=0.0, mode=RobotMode.BLOCKED)
    h.feed(RobotStateReceived(h.now, rid, st.to_bytes()))


def test_a_joint_plan_whose_first_move_the_agent_refuses_is_not_sent() -> None:
    """Seen in benchmarks/dense.py (seed 77): r3 and r5 jammed 0.71 m apart on the
    diagonal, r5 heading north. Their joint plan had r5 turn east in place first while r3
    held; r5's corners would sweep into r3, so its agent refused, r3 waited for r5, and
    both stood frozen for the plan's whole 32 fleet s, three times over. The first
    moves were checked only within one mean lock step (1.2 s), and r5's turn ended
    later. Each robot's whole first move is checked now."""
    h = Harness.make(fast_fleet(2))
    h.all_alive()
    _track_at(h, "r1", 8.75, 3.25, math.pi / 4)
    _track_at(h, "r2", 9.25, 3.75, 1.514)
    tracks = [h.core.robots[r] for r in ("r1", "r2")]
    paths = {"r1": [TimedPoint(8.75, 3.25, math.pi / 4, 0.0),
                    TimedPoint(8.75, 3.25, math.pi / 4, 2.6),
                    TimedPoint(8.25, 3.25, 0.0, 4.5, reverse=True)],
             "r2": [TimedPoint(9.25, 3.75, 1.514, 0.0), TimedPoint(9.75, 3.75, 0.0, 2.4)]}
    assert not h.core.traffic._first_moves_drivable(tracks, paths)
    # r5 first drives straight on north (no turn), away from r3: that it would drive.
    paths["r2"] = [TimedPoint(9.25, 3.75, 1.514, 0.0),
                   TimedPoint(9.25 + 0.5 * math.cos(1.514), 3.75 + 0.5 * math.sin(1.514),
                              1.514, 1.0)]
    paths["r1"] = [TimedPoint(8.75, 3.25, math.pi / 4, 0.0),
                   TimedPoint(8.75, 3.25, math.pi / 4, 1.2),
                   TimedPoint(8.25, 2.75, math.pi / 4, 2.5, reverse=True)]
    assert h.core.traffic._first_moves_drivable(tracks, paths)


def test_robots_still_blocked_under_their_joint_plan_get_a_back_off() -> None:
    """A joint plan freezes its robots until it ends. If they block each other under it
    for `deadlock_s` anyway (an agent refusing a move the search allowed), that is not
    waited out: the yields end, and since the last try for these robots was a joint
    plan, one of them backs off this time."""
    h, mid = _head_on_jammed()
    notes = [c.text for c in commands_of(Notice, h.feed(Tick(h.now)))]
    assert len(notes) == 1 and "joint plan" in notes[0], notes
    traffic, deadlock_s = h.core.traffic, h.core.config.dispatcher.deadlock_s
    ends = max(traffic.yielding.values())
    h.now += 1.0
    _blocked(h, "r1", "r2")  # they do not move: blocked under the joint plan
    _blocked(h, "r2", "r1")
    h.now += deadlock_s - 0.5
    assert not commands_of(Notice, h.feed(Tick(h.now)))  # not yet: it may still clear
    h.now += 0.5
    assert h.now < ends
    notes = [c.text for c in commands_of(Notice, h.feed(Tick(h.now)))]
    assert len(notes) == 2 and "blocked under the moves given" in notes[0], notes
    assert "backs off" in notes[1], notes
    assert h.core.stats["joint_plans"] == 1 and h.core.stats["deadlocks_resolved"] == 2
