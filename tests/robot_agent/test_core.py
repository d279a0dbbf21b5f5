"""The pure agent core: plan adoption, task events, faults, and the yield rule in lockstep."""

from __future__ import annotations

import math

import pytest

from robot_agent.core import AgentCore
from robot_agent.faults import Stall, parse_faults
from schemas.config import AgentConfig, FleetConfig, RobotConfig
from schemas.robot import EventKind, Plan, Pose2D, RobotEvent, RobotMode, RobotState
from tests.robot_agent.geometry import footprints_overlap
from tests.robot_agent.helpers import timed_plan

AGENT = AgentConfig(blocked_replan_s=1.0)


def _fleet(*robots: tuple[str, int]) -> FleetConfig:
    return FleetConfig(fleet="t", agent=AGENT,
                       robots=[RobotConfig(robot_id=r, start=Pose2D(x=0, y=0), priority=p)
                               for r, p in robots])


def _kinds(events: list[RobotEvent]) -> list[EventKind]:
    return [e.kind for e in events]


class Lockstep:
    """Cores exchanging states and plans every tick, as the bus would (serialised)."""

    def __init__(self, cfg: FleetConfig, starts: dict[str, Pose2D]) -> None:
        self.cores = {rid: AgentCore(cfg, rid, pose, 0.0) for rid, pose in starts.items()}
        self.cfg = cfg
        self.events: list[RobotEvent] = []
        self.states: list[RobotState] = []
        self.t = 0.0

    def send_plan(self, plan: Plan) -> None:
        for rid, core in self.cores.items():
            if rid == plan.robot_id:
                self.events += core.on_own_plan(plan.to_bytes())
            else:
                core.on_peer_plan(plan.to_bytes())

    def run(self, until: float, dt: float = 0.1) -> None:
        while self.t < until:
            self.t += dt
            outs = {rid: core.tick(self.t) for rid, core in self.cores.items()}
            for rid, out in outs.items():
                self.events += out.events
                if out.state is None:
                    continue
                self.states.append(out.state)
                for other, core in self.cores.items():
                    if other != rid:
                        core.on_peer_state(out.state.to_bytes())
            self.check_apart()

    def check_apart(self) -> None:
        ids = sorted(self.cores)
        for i, a in enumerate(ids):
            for b in ids[i + 1:]:
                ma, mb = self.cores[a].motion, self.cores[b].motion
                fa, fb = self.cfg.robot(a).footprint, self.cfg.robot(b).footprint
                assert not footprints_overlap(fa, (ma.x, ma.y, ma.theta),
                                              fb, (mb.x, mb.y, mb.theta)), (self.t, a, b)


def test_accepts_plan_near_pose_and_rejects_far_one() -> None:
    """A plan starting near the robot is accepted; one starting far is refused with the distance."""
    cfg = _fleet(("r1", 0))
    core = AgentCore(cfg, "r1", Pose2D(x=1.0, y=1.0), 0.0)
    kin = cfg.robot("r1").kinematics
    far = timed_plan("r1", [(5.0, 5.0), (6.0, 5.0)], 0.0, 1.0, kin, plan_id="far")
    [ev] = core.on_own_plan(far.to_bytes())
    assert ev.kind == EventKind.PLAN_REJECTED and ev.plan_id == "far"
    assert "5.66 m" in (ev.reason or "") and "tolerance" in (ev.reason or "")
    near = timed_plan("r1", [(1.3, 1.0), (4.0, 1.0)], 0.0, 1.0, kin, plan_id="near")
    assert _kinds(core.on_own_plan(near.to_bytes())) == [EventKind.PLAN_ACCEPTED]
    assert core.on_own_plan(near.to_bytes()) == []  # same revision again: stale, silent
    older = near.model_copy(update={"revision": 0})
    assert core.on_own_plan(older.to_bytes()) == []
    core.tick(0.5)
    assert core.state_message(0.5).plan_id == "near"


def test_malformed_plan_payload_is_refused_naming_the_problem() -> None:
    """Garbage and schema-invalid plans give plan_rejected events and do not crash the core."""
    core = AgentCore(_fleet(("r1", 0)), "r1", Pose2D(x=0.0, y=0.0), 0.0)
    [ev] = core.on_own_plan(b"{not json")
    assert ev.kind == EventKind.PLAN_REJECTED and "malformed plan" in (ev.reason or "")
    bad = (b'{"robot_id":"r1","plan_id":"p","revision":1,'
           b'"waypoints":[{"x":0,"y":0,"theta":0,"t":5},{"x":1,"y":0,"theta":0,"t":2}]}')
    [ev] = core.on_own_plan(bad)
    assert "waypoints.1.t" in (ev.reason or "")
    other = timed_plan("r2", [(0.0, 0.0), (1.0, 0.0)], 0.0, 0.0,
                       _fleet(("r1", 0)).robot("r1").kinematics)
    [ev] = core.on_own_plan(other.to_bytes())
    assert "for robot 'r2'" in (ev.reason or "")
    assert core.tick(0.1).state is not None


def test_task_events_carry_ids_and_fleet_stamps() -> None:
    """Arrived/started/done are reported with task and order ids at their exact fleet times."""
    cfg = _fleet(("r1", 0))
    kin = cfg.robot("r1").kinematics
    plan = timed_plan("r1", [(0.0, 0.0), (3.0, 0.0)], 0.0, 1.0, kin, tasks=[(1, 8.0, 2.0)])
    sim = Lockstep(cfg, {"r1": Pose2D(x=0.0, y=0.0)})
    sim.send_plan(plan)
    sim.run(12.0, dt=0.3)
    tasks = {e.kind: e for e in sim.events if e.task_id}
    assert tasks[EventKind.TASK_ARRIVED].stamp == pytest.approx(plan.waypoints[1].t)
    assert tasks[EventKind.TASK_STARTED].stamp == pytest.approx(8.0)
    assert tasks[EventKind.TASK_DONE].stamp == pytest.approx(10.0)
    assert tasks[EventKind.TASK_DONE].order_id == "order1"
    modes = [(s.stamp, s.mode) for s in sim.states]
    assert any(m == RobotMode.SERVING and 8.0 < t < 10.0 for t, m in modes)
    assert modes[-1][1] == RobotMode.IDLE


def test_fault_spec_parsing_names_bad_items() -> None:
    """The fault spec parses, and each bad item is named in the error."""
    f = parse_faults("slowdown=0.5,stall=12:5,crash=30,drop_state=0.1")
    assert (f.slowdown, f.stalls, f.crash_at, f.drop_state) == (0.5, (Stall(12, 5),), 30, 0.1)
    from robot_agent.errors import FaultSpecError

    for bad, needle in [("slowdown=fast", "'slowdown=fast'"), ("stall=12", "stall=T:D"),
                        ("warp=9", "unknown fault 'warp'"), ("drop_state=1.5", "[0, 1)"),
                        ("crash", "NAME=VALUE"), ("crash=1,crash=2", "more than once")]:
        with pytest.raises(FaultSpecError, match=None) as exc:
            parse_faults(bad)
        assert needle in str(exc.value), (bad, str(exc.value))


def test_stall_crash_and_dropped_states() -> None:
    """A stall freezes the robot in fault mode; crash asks for exit; drop_state drops some."""
    cfg = _fleet(("r1", 0))
    kin = cfg.robot("r1").kinematics
    core = AgentCore(cfg, "r1", Pose2D(x=0.0, y=0.0), 0.0,
                     faults=parse_faults("stall=2:3,crash=9,drop_state=0.3"), seed=7)
    core.on_own_plan(timed_plan("r1", [(0.0, 0.0), (8.0, 0.0)], 0.0, 0.0, kin).to_bytes())
    outs = []
    t = 0.0
    while t < 8.9:
        t += 0.1
        outs.append((t, core.tick(t), core.motion.x))
    during = [(x, o) for tt, o, x in outs if 2.05 < tt < 4.95]
    assert len({x for x, _ in during}) == 1
    assert all(core_mode == RobotMode.FAULT for core_mode in
               [o.state.mode for _, o in during if o.state is not None])
    faults = [e for _, o, _ in outs for e in o.events if e.kind == EventKind.FAULT]
    assert len(faults) == 2 and "stall injected" in (faults[0].reason or "")
    dropped = sum(o.state is None for _, o, _ in outs)
    assert 0.15 * len(outs) < dropped < 0.45 * len(outs)
    assert core.tick(9.0).crash


def _head_on(sim: Lockstep, kin_cfg: FleetConfig, y1: float = 5.0, y2: float = 5.0) -> None:
    kin = kin_cfg.robot("r1").kinematics
    sim.send_plan(timed_plan("r1", [(2.0, y1), (14.0, y1)], 0.0, 1.0, kin))
    sim.send_plan(timed_plan("r2", [(14.0, y2), (2.0, y2)], math.pi, 1.0, kin))


@pytest.mark.parametrize("dt", [0.1, 0.4])
def test_head_on_lower_yields_both_block_and_ask_for_replan(dt: float) -> None:
    """Head-on in one corridor: r1 (lower) yields first, r2 then stops, both request a replan."""
    cfg = _fleet(("r1", 0), ("r2", 5))
    sim = Lockstep(cfg, {"r1": Pose2D(x=2.0, y=5.0), "r2": Pose2D(x=14.0, y=5.0, theta=math.pi)})
    _head_on(sim, cfg)
    sim.run(16.0, dt)
    blocked = [s for s in sim.states if s.mode == RobotMode.BLOCKED]
    assert blocked and blocked[0].robot_id == "r1"
    assert {s.robot_id for s in blocked} == {"r1", "r2"}
    replans = [e for e in sim.events if e.kind == EventKind.REPLAN_REQUESTED]
    assert {e.robot_id for e in replans} == {"r1", "r2"}
    c = replans[0].conflict
    assert c is not None and set(c.robots) == {"r1", "r2"} and 2.0 < c.x < 14.0
    assert any(e.kind == EventKind.CONFLICT_DETECTED for e in sim.events)
    gap = abs(sim.cores["r1"].motion.x - sim.cores["r2"].motion.x)
    assert 0.6 < gap < 4.5


def test_crossing_higher_passes_lower_waits_then_goes() -> None:
    """Crossing paths: the lower robot waits, the higher passes, then the lower finishes."""
    cfg = _fleet(("r1", 0), ("r2", 5))
    kin = cfg.robot("r1").kinematics
    sim = Lockstep(cfg, {"r1": Pose2D(x=2.0, y=5.0), "r2": Pose2D(x=6.0, y=1.0,
                                                                  theta=math.pi / 2)})
    sim.send_plan(timed_plan("r1", [(2.0, 5.0), (10.0, 5.0)], 0.0, 1.0, kin))
    sim.send_plan(timed_plan("r2", [(6.0, 1.0), (6.0, 10.0)], math.pi / 2, 1.0, kin))
    sim.run(25.0)
    assert any(s.robot_id == "r1" and s.mode == RobotMode.BLOCKED for s in sim.states)
    assert not any(s.robot_id == "r2" and s.mode == RobotMode.BLOCKED for s in sim.states)
    assert sim.cores["r1"].motion.x == pytest.approx(10.0)
    assert sim.cores["r2"].motion.y == pytest.approx(10.0)


def test_safety_layer_holds_without_any_prediction() -> None:
    """A peer with no plan known standing in the way stops the robot before contact."""
    cfg = _fleet(("r1", 0), ("r2", 0))
    kin = cfg.robot("r1").kinematics
    sim = Lockstep(cfg, {"r1": Pose2D(x=2.0, y=5.0), "r2": Pose2D(x=6.0, y=5.0)})
    sim.send_plan(timed_plan("r1", [(2.0, 5.0), (10.0, 5.0)], 0.0, 0.5, kin))
    sim.run(10.0, dt=0.4)
    assert sim.cores["r1"].motion.x < 6.0 - 0.6
    assert sim.cores["r1"].mode == RobotMode.BLOCKED


def test_following_in_the_same_direction_is_not_a_conflict() -> None:
    """A robot 1.5 m behind another on the same schedule never blocks."""
    cfg = _fleet(("r1", 0), ("r2", 0))
    kin = cfg.robot("r1").kinematics
    sim = Lockstep(cfg, {"r1": Pose2D(x=1.0, y=5.0), "r2": Pose2D(x=2.5, y=5.0)})
    sim.send_plan(timed_plan("r1", [(1.0, 5.0), (10.0, 5.0)], 0.0, 1.0, kin))
    sim.send_plan(timed_plan("r2", [(2.5, 5.0), (11.5, 5.0)], 0.0, 1.0, kin))
    sim.run(14.0)
    assert not [e for e in sim.events if e.kind == EventKind.CONFLICT_DETECTED]
    assert sim.cores["r1"].motion.x == pytest.approx(10.0)


@pytest.mark.parametrize("seed", [3, 11, 24])
def test_random_crossing_traffic_never_overlaps(seed: int) -> None:
    """Four robots on random routes through 8 x 8 m, no dispatcher: footprints stay apart."""
    import random

    rng = random.Random(seed)
    cfg = _fleet(*[(f"r{i}", rng.randint(0, 2)) for i in range(4)])
    kin = cfg.robots[0].kinematics
    starts: list[tuple[float, float]] = []
    while len(starts) < 4:
        p = (rng.uniform(1, 9), rng.uniform(1, 9))
        if all(math.hypot(p[0] - q[0], p[1] - q[1]) > 1.2 for q in starts):
            starts.append(p)
    plans = []
    poses = {}
    for i, a in enumerate(starts):
        route = [a] + [(rng.uniform(1, 9), rng.uniform(1, 9)) for _ in range(3)]
        theta = math.atan2(route[1][1] - a[1], route[1][0] - a[0])
        poses[f"r{i}"] = Pose2D(x=a[0], y=a[1], theta=theta)
        plans.append(timed_plan(f"r{i}", route, theta, 1.0, kin))
    sim = Lockstep(cfg, poses)
    for plan in plans:
        sim.send_plan(plan)
    sim.run(40.0, dt=0.2)  # check_apart runs after every tick
    assert any(s.mode == RobotMode.MOVING for s in sim.states)


def test_replan_during_service_reports_each_task_event_once() -> None:
    """A new revision that keeps the task being served at wp0 does not re-report it."""
    cfg = _fleet(("r1", 0))
    kin = cfg.robot("r1").kinematics
    plan = timed_plan("r1", [(0.0, 0.0), (3.0, 0.0)], 0.0, 1.0, kin, tasks=[(1, 0.0, 6.0)])
    sim = Lockstep(cfg, {"r1": Pose2D(x=0.0, y=0.0)})
    sim.send_plan(plan)
    arrival = plan.waypoints[1].t
    sim.run(arrival + 2.0)
    core = sim.cores["r1"]
    assert core.mode == RobotMode.SERVING
    task = plan.tasks[0]
    # Remaining service (4 s) at wp0, then on: as the dispatcher rebases a plan.
    tail = timed_plan("r1", [(3.0, 0.0), (3.0, 2.0)], 0.0, sim.t + 4.0, kin)
    rest = Plan(robot_id="r1", plan_id="p1", revision=1,
                waypoints=[tail.waypoints[0].model_copy(update={"t": sim.t}), *tail.waypoints],
                tasks=[task.model_copy(update={"waypoint_index": 0, "service_time": 4.0})])
    sim.send_plan(rest)
    sim.run(sim.t + 8.0)
    kinds = [e.kind for e in sim.events if e.task_id == task.task_id]
    assert kinds == [EventKind.TASK_ARRIVED, EventKind.TASK_STARTED, EventKind.TASK_DONE]
    assert core.motion.y == pytest.approx(2.0)


def test_empty_plan_stops_the_robot_and_is_acknowledged() -> None:
    """A plan with no waypoints is accepted: the robot stops and reports that plan."""
    cfg = _fleet(("r1", 0))
    kin = cfg.robot("r1").kinematics
    core = AgentCore(cfg, "r1", Pose2D(x=0.0, y=0.0), 0.0)
    core.on_own_plan(timed_plan("r1", [(0.0, 0.0), (8.0, 0.0)], 0.0, 0.0, kin).to_bytes())
    core.tick(3.0)
    stop_plan = Plan(robot_id="r1", plan_id="p1", revision=1, waypoints=[])
    assert _kinds(core.on_own_plan(stop_plan.to_bytes())) == [EventKind.PLAN_ACCEPTED]
    x = core.motion.x
    out = core.tick(5.0)
    assert out.state is not None and out.state.revision == 1
    assert out.state.mode == RobotMode.IDLE and core.motion.x == x


def test_a_lost_peer_leaves_the_floor_unless_it_speaks_again() -> None:
    """A dead agent's robot stops blocking; a stale state does not revive it, a newer one does."""
    cfg = _fleet(("r1", 0), ("r2", 0))
    kin = cfg.robot("r1").kinematics
    r1 = AgentCore(cfg, "r1", Pose2D(x=2.0, y=5.0), 0.0)
    ghost = RobotState(robot_id="r2", stamp=0.5, pose=Pose2D(x=6.0, y=5.0), speed=0.0,
                       mode=RobotMode.IDLE)
    r1.on_peer_state(ghost.to_bytes())
    r1.on_own_plan(timed_plan("r1", [(2.0, 5.0), (10.0, 5.0)], 0.0, 0.5, kin).to_bytes())
    t = 0.0
    while t < 8.0:
        t += 0.2
        r1.tick(t)
    assert r1.mode == RobotMode.BLOCKED and r1.motion.x < 6.0 - 0.6
    r1.on_peer_lost("r2")
    r1.on_peer_state(ghost.to_bytes())  # in flight from before the loss: ignored
    while t < 30.0:
        t += 0.2
        r1.tick(t)
    assert r1.motion.x == pytest.approx(10.0)
    back = ghost.model_copy(update={"stamp": t, "pose": Pose2D(x=10.5, y=7.0)})
    r1.on_peer_state(back.to_bytes())
    assert "r2" in r1.peers


def test_a_peer_state_from_the_future_is_ignored() -> None:
    """A forged peer state stamped far ahead neither registers nor shadows real reports."""
    cfg = _fleet(("r1", 0), ("r2", 0))
    r1 = AgentCore(cfg, "r1", Pose2D(x=2.0, y=5.0), 0.0)
    forged = RobotState(robot_id="r2", stamp=1e9, pose=Pose2D(x=6.0, y=5.0), speed=0.0,
                        mode=RobotMode.IDLE)
    r1.on_peer_state(forged.to_bytes())
    assert "r2" not in r1.peers
    real = forged.model_copy(update={"stamp": 0.1})
    r1.on_peer_state(real.to_bytes())
    assert r1.peers["r2"].state == real


def test_plans_of_a_deposed_dispatchers_epoch_are_dropped() -> None:
    """Once a plan of epoch 7 was seen (own or a peer's), an epoch-5 plan is dropped whatever
    its id: no adoption, no event, no acknowledgement; a republished plan teaches the epoch."""
    cfg = _fleet(("r1", 0), ("r2", 1))
    core = AgentCore(cfg, "r1", Pose2D(x=1.0, y=1.0), 0.0)
    kin = cfg.robot("r1").kinematics
    old = timed_plan("r1", [(1.2, 1.0), (4.0, 1.0)], 0.0, 0.0, kin, plan_id="r1.a",
                     revision=3).model_copy(update={"epoch": 5})
    assert _kinds(core.on_own_plan(old.to_bytes())) == [EventKind.PLAN_ACCEPTED]
    # The new leader republishes the same plan under its epoch: stale, but epoch 7 learnt.
    assert core.on_own_plan(old.model_copy(update={"epoch": 7}).to_bytes()) == []
    assert core.follower.epoch == 7
    from schemas.robot import DoneAck

    deposed = timed_plan("r1", [(1.2, 1.0), (2.0, 3.0)], 0.0, 0.5, kin, plan_id="r1.a",
                         revision=4).model_copy(update={
                             "epoch": 5, "done_ack": DoneAck(incarnation="x", seq=1)})
    assert core.on_own_plan(deposed.to_bytes()) == []
    assert core.follower.old_epoch == 1 and "epoch 5" in core.follower.dropped
    core.tick(0.5)
    assert (core.state_message(0.5).plan_id, core.state_message(0.5).revision) == ("r1.a", 3)
    # Learnt from a peer's plan too: an epoch-8 plan of r2 makes epoch-7 plans of r1 stale.
    peer = timed_plan("r2", [(9.0, 9.0), (9.0, 8.0)], 0.0, 0.5, kin, plan_id="r2.b",
                      revision=9).model_copy(update={"epoch": 8})
    core.on_peer_plan(peer.to_bytes(), "r2")
    new = deposed.model_copy(update={"plan_id": "r1.b", "revision": 10, "epoch": 7})
    assert core.on_own_plan(new.to_bytes()) == [] and core.follower.old_epoch == 2
    newer = new.model_copy(update={"epoch": 8})
    assert _kinds(core.on_own_plan(newer.to_bytes())) == [EventKind.PLAN_ACCEPTED]


def test_a_paused_robot_brakes_holds_and_finishes_its_task_once_resumed() -> None:
    """An operator's pause mid-run: the robot decelerates within its kinematics, stands
    still in mode waiting with `paused` for as long as the pause lasts, and on resume
    drives on and serves its task (late by about the pause: the plan's clock ran on)."""
    cfg = _fleet(("r1", 0))
    kin = cfg.robot("r1").kinematics
    core = AgentCore(cfg, "r1", Pose2D(x=0.0, y=0.0), 0.0)
    plan = timed_plan("r1", [(0.0, 0.0), (10.0, 0.0)], 0.0, 0.0, kin, tasks=[(1, 0.0, 1.0)])
    core.on_own_plan(plan.to_bytes())
    t, states, events = 0.0, [], []

    def run(until: float) -> None:
        nonlocal t
        while t < until - 1e-9:
            t += 0.1
            out = core.tick(t)
            events.extend(out.events)
            assert out.state is not None
            states.append(out.state)

    run(3.0)
    assert core.motion.speed > 0.3
    assert core.set_paused(True) and not core.set_paused(True)  # idempotent
    stop_by = 3.0 + core.motion.speed / kin.max_decel + 0.2  # braking time, 2 ticks margin
    run(10.0)
    held = [s for s in states if s.stamp >= stop_by]
    assert held and {(s.pose.x, s.speed, s.mode, s.paused) for s in held} == {
        (held[0].pose.x, 0.0, RobotMode.WAITING, True)}
    assert held[0].pose.x < 10.0 - 1.0  # stopped on its way, not at the station
    assert not any(e.kind == EventKind.TASK_ARRIVED for e in events)
    assert core.set_paused(False)
    run(25.0)
    done = [e for e in events if e.kind == EventKind.TASK_DONE]
    assert len(done) == 1 and done[0].stamp > plan.waypoints[-1].t + 5.0
    assert not states[-1].paused and core.motion.x == pytest.approx(10.0)
