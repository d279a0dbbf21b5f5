"""The pure agent core: time ticks and decoded bus inputs in, state messages and events out.

No bus, no clock, no threads: the Zenoh shell (`robot_agent.service`) feeds
payloads and fleet times, and publishes what `tick` returns. Tests drive
several cores in lockstep to check the yield rule without processes.

Per tick the core (1) applies faults, (2) predicts its own footprint and every
peer's over `agent.horizon_s` and applies the yield rule of
`robot_agent.conflicts`, (3) moves, but never into a pose whose inflated
footprint overlaps a peer's reported footprint or its short-horizon prediction
(the last safety layer, which holds even when the dispatcher is gone), and
(4) asks for a replan after `agent.blocked_replan_s` of being blocked.
"""

from __future__ import annotations

import math
import random
import secrets
import zlib
from collections import deque
from dataclasses import dataclass, field

from planner.motion import wrap_angle
from robot_agent.conflicts import (
    Conflict,
    PoseT,
    first_overlap,
    is_static,
    must_yield,
    overlap,
    rank,
    swept,
)
from robot_agent.faults import Faults, Stall
from robot_agent.follower import PlanFollower, Verdict
from robot_agent.kinematics import Gate, MotionEvent, MotionState, advance, predict, scaled
from schemas.config import FleetConfig, Footprint, Kinematics, RobotConfig
from schemas.errors import SchemaError
from schemas.robot import (
    MAX_DONE_LISTED,
    DoneAck,
    DoneTask,
    EventKind,
    Plan,
    Pose2D,
    RobotEvent,
    RobotMode,
    RobotState,
)
from schemas.robot import Conflict as ConflictMsg

PREDICT_DT = 0.1  # fleet s between predicted samples (0.1 m at 1 m/s, well under a footprint)
SAFETY_HORIZON_S = 0.5  # fleet s of a peer's predicted motion the last safety layer keeps clear of
RESUME_CLEAR_S = 0.3  # fleet s a blocked robot waits with a clear horizon before it moves again
STALE_PEER_S = 1.5  # fleet s without a state after which a peer is held static at its last pose
STALE_PERIODS = 5  # ... or this many state periods, when states come less often
PLANS_KEPT = 4  # per peer: its state may name a revision older than the newest plan seen


@dataclass
class Peer:
    """What this agent knows about another robot."""

    robot_id: str
    footprint: Footprint
    kinematics: Kinematics
    priority: int
    state: RobotState | None = None
    plans: dict[tuple[str, int], Plan] = field(default_factory=dict)
    _motion: MotionState | None = None

    def motion(self) -> MotionState | None:
        if self.state is None:
            return None
        if self._motion is None:
            st = self.state
            plan = self.plans.get((st.plan_id, st.revision)) if st.plan_id is not None \
                and st.revision is not None else None
            self._motion = MotionState.from_report(
                plan, st.pose.x, st.pose.y, st.pose.theta, st.speed, st.waypoint_index, st.mode,
                st.stamp, self.kinematics)
        return self._motion


@dataclass(frozen=True)
class TickOutput:
    """What the shell publishes after a tick; `crash` asks it to exit hard."""

    state: RobotState | None
    events: list[RobotEvent]
    crash: bool = False


class AgentCore:
    """One simulated robot's decisions."""

    def __init__(self, config: FleetConfig, robot_id: str, start: Pose2D, t: float,
                 faults: Faults | None = None, seed: int | None = None,
                 state_period: float = 0.1, incarnation: str | None = None,
                 max_gap: float = math.inf, future_stamp: float = 5.0) -> None:
        """`state_period` is the fleet seconds between peers' states (a wall-rate cap
        stretches it at high speed factors); a peer silent for several periods is
        held static where it was last seen (a crashed robot stops where it is).

        `max_gap` is the longest jump of fleet time one tick may cover: a process
        that was frozen longer (past its liveliness lease) has lost its tasks to
        other robots, so it stops and waits for a new plan instead of reporting
        the whole gap's work done in one tick."""
        self.config = config
        self.robot: RobotConfig = config.robot(robot_id)
        self.robot_id = robot_id
        self.faults = faults or Faults()
        self.kin = scaled(self.robot.kinematics, self.faults.slowdown)
        self.agent = config.agent
        self.rank = rank(self.robot.priority, robot_id)
        self.follower = PlanFollower(robot_id, self.agent.plan_start_tolerance_m)
        self.motion = MotionState.idle(start.x, start.y, start.theta, t)
        self.peers: dict[str, Peer] = {}
        self._rng = random.Random(zlib.crc32(robot_id.encode()) if seed is None else seed)
        self._blocked_since: float | None = None
        self._clear_since: float | None = None
        self._last_replan: float | None = None
        self._in_conflict: set[str] = set()
        self._stall: Stall | None = None
        self.paused = False  # an operator's pause (`set_paused`): brake and hold
        self._mode = RobotMode.IDLE
        self._stale_after = max(STALE_PEER_S, STALE_PERIODS * state_period)
        # (order_id, task_id, kind) already reported: a new plan that keeps a task at the
        # robot's stop re-arrives there, but the dispatcher hears of it once.
        self._reported: set[tuple[str, str, EventKind]] = set()
        # Peers whose liveliness token is gone, with the stamp of their last state: a
        # simulated robot exists only while its process runs, so a dead agent leaves the
        # floor (it must not stay a ghost obstacle on a station its tasks move to). States
        # stamped after the loss (a frozen process resumed) bring it back.
        self._gone: dict[str, float] = {}
        self.max_gap = max_gap
        self.future_stamp = future_stamp  # fleet s a peer's stamp may be ahead of ours
        self.completions = Completions(incarnation or secrets.token_hex(4))

    # -- inputs ---------------------------------------------------------------------------

    def on_own_plan(self, payload: bytes) -> list[RobotEvent]:
        """A payload from this robot's plan key: adopt, ignore (stale) or refuse it."""
        st = self.motion
        decision = self.follower.decide_bytes(payload, st.x, st.y)
        plan = decision.plan
        if decision.verdict == Verdict.OLD_EPOCH:
            return []  # not even its acknowledgement: a deposed dispatcher's word
        if plan is not None and plan.robot_id == self.robot_id:
            self.completions.acknowledge(plan.done_ack)
        if decision.verdict == Verdict.STALE:
            return []
        if decision.verdict == Verdict.REJECT:
            ev = self._event(EventKind.PLAN_REJECTED, st.t, reason=decision.reason,
                             plan_id=plan.plan_id if plan else None,
                             revision=plan.revision if plan else None)
            return [ev]
        assert plan is not None
        self.motion = MotionState.adopt(plan, st, st.t, self.kin)
        self._blocked_since = self._clear_since = self._last_replan = None
        events = [self._event(EventKind.PLAN_ACCEPTED, st.t, plan_id=plan.plan_id,
                              revision=plan.revision)]
        events += self._already_done(plan, st.t)
        if self.motion.visit is not None:
            events += self._task_events([MotionEvent("task_arrived", st.t, self.motion.route.tasks[
                s.task]) for s in self.motion.visit.services])
        return events

    def _already_done(self, plan: Plan, t: float) -> list[RobotEvent]:
        """Tasks of `plan` this robot finished before: reported done again, never served.

        The dispatcher planned them because it missed the completion; the robot passes
        by without a second service, and its events for them are suppressed."""
        out = []
        for pt in plan.tasks:
            key = (pt.order_id, pt.task_id)
            if not self.completions.finished(key):
                continue
            for kind in (EventKind.TASK_ARRIVED, EventKind.TASK_STARTED, EventKind.TASK_DONE):
                self._reported.add((*key, kind))
            out.append(self._event(EventKind.TASK_DONE, t, task_id=pt.task_id,
                                   order_id=pt.order_id, plan_id=plan.plan_id,
                                   revision=plan.revision, reason="already done"))
        return out

    def on_peer_state(self, payload: bytes, sender: str | None = None) -> None:
        """Another robot's state report, from the key of robot `sender`.

        Identity comes from the key: a state whose `robot_id` is not its sender's is
        ignored (a robot could otherwise pose as another and blind every safety layer
        to it), as are malformed or own ones."""
        try:
            msg = RobotState.from_bytes(payload)
        except SchemaError:
            return
        if msg.robot_id == self.robot_id or (sender is not None and msg.robot_id != sender):
            return
        if msg.stamp > self.motion.t + self.future_stamp:
            return  # from the future: a forged or broken clock must not shadow real reports
        gone_at = self._gone.get(msg.robot_id)
        if gone_at is not None:
            if msg.stamp <= gone_at:
                return  # in flight from before the loss
            del self._gone[msg.robot_id]
        peer = self._peer(msg.robot_id)
        if peer.state is not None and msg.stamp < peer.state.stamp:
            return
        peer.state = msg
        peer._motion = None

    def on_peer_lost(self, robot_id: str) -> None:
        """A peer's liveliness token vanished (killed, crashed or frozen past its lease)."""
        peer = self.peers.pop(robot_id, None)
        if robot_id == self.robot_id:
            return
        self._gone[robot_id] = peer.state.stamp if peer and peer.state else -1.0
        self._in_conflict.discard(robot_id)

    def on_peer_plan(self, payload: bytes, key_robot: str | None = None) -> None:
        """Another robot's plan, from robot `key_robot`'s plan key (kept to predict it)."""
        try:
            plan = Plan.from_bytes(payload)
        except SchemaError:
            return
        if plan.robot_id == self.robot_id or (key_robot is not None
                                              and plan.robot_id != key_robot):
            return
        # Its epoch is learnt (own plans of a lower one are then dropped), but the plan is
        # kept whatever its epoch: it predicts the peer only while the peer's state names it.
        self.follower.saw_epoch(plan.epoch)
        peer = self._peer(plan.robot_id)
        peer.plans[(plan.plan_id, plan.revision)] = plan
        while len(peer.plans) > PLANS_KEPT:
            peer.plans.pop(next(iter(peer.plans)))
        peer._motion = None

    def set_paused(self, paused: bool) -> bool:
        """An operator's pause or resume; True when it changed anything.

        Paused, the robot brakes to a halt on its path (as when it yields) and holds
        there, reporting mode `waiting` and `paused`; its plan's clock runs on, so on
        resume it is behind and the dispatcher replans it as any robot that fell behind.
        A service under way still ends (a pick is not left half done)."""
        changed = paused != self.paused
        self.paused = paused
        return changed

    # -- the tick -------------------------------------------------------------------------

    def tick(self, t: float) -> TickOutput:
        """Advance to fleet time `t`: decide, move, report."""
        events: list[RobotEvent] = []
        f = self.faults
        if f.crash_at is not None and t >= f.crash_at:
            events.append(self._event(EventKind.FAULT, t,
                                      reason=f"crash injected at t={f.crash_at:g}"))
            return TickOutput(None, events, crash=True)
        t = max(t, self.motion.t)
        if t - self.motion.t > self.max_gap:
            events.append(self._resume_after_gap(t))
        stall = f.stall_at(t)
        if stall is not None and self._stall is None:
            events.append(self._event(EventKind.FAULT, t, reason=(
                f"stall injected: no motion from t={stall.start:g} for {stall.duration:g} s")))
        elif stall is None and self._stall is not None:
            events.append(self._event(EventKind.FAULT, t, reason="stall over: moving again"))
        self._stall = stall

        horizon = self.agent.horizon_s
        if self._blocked_since is not None:
            # Resume only if the way stays clear for a full stop more: a robot that
            # halted at the edge of the horizon would otherwise creep forward.
            horizon += self.kin.max_speed / self.kin.max_decel
        n = max(1, math.ceil(horizon / PREDICT_DT))
        times = [t + k * PREDICT_DT for k in range(n + 1)]
        near = self._near_peers(times)
        conflict, yielding = self._predict(times, near, events)
        blocked = False
        gate: Gate = "go"
        if stall is not None:
            gate = "freeze"
        elif self.paused:
            gate = "brake"
        elif yielding:
            gate, blocked = "brake", True
            self._clear_since = None
        elif self._blocked_since is not None:
            # Hysteresis: a horizon that just cleared may flicker back.
            self._clear_since = t if self._clear_since is None else self._clear_since
            if t - self._clear_since < RESUME_CLEAR_S:
                gate, blocked = "brake", True

        prev = self.motion
        cand, mevents = advance(prev, t, self.kin, gate)
        unsafe = self._unsafe(prev, cand, near)
        if unsafe is not None:
            cand, mevents = advance(prev, t, self.kin, "freeze")
            blocked = True
            conflict = conflict or unsafe
        self.motion = cand
        events += self._task_events(mevents)

        if blocked and stall is None:
            if self._blocked_since is None:
                self._blocked_since = t
            wait = self.agent.blocked_replan_s - 1e-9  # ticks are sums of floats
            due = self._last_replan is None or t - self._last_replan >= wait
            if conflict is not None and t - self._blocked_since >= wait and due:
                self._last_replan = t
                events.append(self._event(
                    EventKind.REPLAN_REQUESTED, t, plan_id=self._plan_id(),
                    revision=self._revision(), conflict=self._conflict_msg(conflict),
                    reason=f"blocked by {conflict.other} for "
                           f"{t - self._blocked_since:.1f} s"))
        elif stall is None:
            self._blocked_since = self._clear_since = None

        if stall is not None:
            self._mode = RobotMode.FAULT
        elif self.paused and cand.speed == 0.0 and cand.mode() != RobotMode.SERVING:
            self._mode = RobotMode.WAITING
        elif blocked:
            self._mode = RobotMode.BLOCKED
        else:
            self._mode = cand.mode()
        state: RobotState | None = self.state_message(t)
        if f.drop_state > 0 and self._rng.random() < f.drop_state:
            state = None
        return TickOutput(state, events)

    def _resume_after_gap(self, t: float) -> RobotEvent:
        """Frozen past the lease: stand still where it was and wait for a new plan."""
        m = self.motion
        gap = t - m.t
        self.motion = MotionState.idle(m.x, m.y, m.theta, t)
        self._blocked_since = self._clear_since = None
        return self._event(EventKind.FAULT, t, reason=(
            f"resumed after {gap:.1f} fleet s without a tick (more than the "
            f"{self.max_gap:.1f} s lease): plan dropped, waiting for a new one"))

    def state_message(self, t: float) -> RobotState:
        m = self.motion
        task = m.current_task() if m.plan is not None else None
        c = self.completions
        rejected = self.follower.rejected
        return RobotState(
            robot_id=self.robot_id, stamp=t, pose=Pose2D(x=m.x, y=m.y, theta=_wrap(m.theta)),
            speed=m.speed, plan_id=self._plan_id(), revision=self._revision(),
            waypoint_index=m.waypoint_index, mode=self._mode,
            task_id=task.task_id if task else None, incarnation=c.incarnation,
            done_seq=c.seq, done=c.unacknowledged(),
            rejected_plan_id=rejected[0] if rejected else None,
            rejected_revision=rejected[1] if rejected else None, paused=self.paused)

    @property
    def mode(self) -> RobotMode:
        return self._mode

    # -- helpers --------------------------------------------------------------------------

    def _near_peers(self, times: list[float]) -> dict[str, list[PoseT]]:
        """Predicted poses at `times` of every peer that could come near this robot by then.

        Peers farther than both robots can drive over the horizon are skipped, which
        keeps a tick cheap in a big fleet.
        """
        out: dict[str, list[PoseT]] = {}
        m = self.motion
        span = times[-1] - times[0]
        reach = self.kin.max_speed * span + self.robot.footprint.bounding_radius \
            + self.agent.safety_margin_m
        for peer in self.peers.values():
            st = peer.state
            if st is None:
                continue
            their = peer.kinematics.max_speed * (span + max(times[0] - st.stamp, 0.0)) \
                + peer.footprint.bounding_radius
            if math.hypot(st.pose.x - m.x, st.pose.y - m.y) > reach + their:
                continue
            out[peer.robot_id] = self._peer_poses(peer, times)
        return out

    def _predict(self, times: list[float], near: dict[str, list[PoseT]],
                 events: list[RobotEvent]) -> tuple[Conflict | None, bool]:
        """Earliest predicted conflict over `times` and whether this robot must yield."""
        t = times[0]
        mine = predict(self.motion, times, self.kin)
        found: list[Conflict] = []
        now_conflict: set[str] = set()
        if not is_static(mine):
            for rid, theirs in near.items():
                peer = self.peers[rid]
                k = first_overlap(self.robot.footprint, mine, peer.footprint, theirs,
                                  self.agent.safety_margin_m)
                if k is None:
                    continue
                c = Conflict(peer.robot_id, times[k], (mine[k][0] + theirs[k][0]) / 2,
                             (mine[k][1] + theirs[k][1]) / 2,
                             must_yield(self.rank, rank(peer.priority, peer.robot_id),
                                        is_static(theirs)))
                found.append(c)
                now_conflict.add(peer.robot_id)
                if peer.robot_id not in self._in_conflict:
                    events.append(self._event(
                        EventKind.CONFLICT_DETECTED, t, plan_id=self._plan_id(),
                        revision=self._revision(), conflict=self._conflict_msg(c),
                        reason="yielding" if c.yield_ else "keeping right of way"))
        self._in_conflict = now_conflict
        if not found:
            return None, False
        yielding = [c for c in found if c.yield_]
        pick = min(yielding or found, key=lambda c: c.t)
        return pick, bool(yielding)

    def _peer_poses(self, peer: Peer, times: list[float]) -> list[PoseT]:
        st = peer.state
        assert st is not None
        motion = peer.motion()
        if motion is None or times[0] - st.stamp > self._stale_after:
            pose = (st.pose.x, st.pose.y, st.pose.theta)
            return [pose] * len(times)
        return predict(motion, times, peer.kinematics)

    def _unsafe(self, prev: MotionState, cand: MotionState,
                near: dict[str, list[PoseT]]) -> Conflict | None:
        """The last safety layer: a peer that the move from `prev` to `cand` would run into.

        Checked against each near peer's reported pose and its first
        SAFETY_HORIZON_S of predicted poses (`near` starts at this tick's time).
        """
        a: PoseT = (prev.x, prev.y, prev.theta)
        b: PoseT = (cand.x, cand.y, cand.theta)
        if a == b:
            return None
        path = swept(a, b)
        step = _dist(a, b)
        margin = self.agent.safety_margin_m
        fp = self.robot.footprint
        k = max(1, math.ceil(SAFETY_HORIZON_S / PREDICT_DT))
        for rid, poses in near.items():
            peer = self.peers[rid]
            st = peer.state
            assert st is not None
            here = (st.pose.x, st.pose.y, st.pose.theta)
            reach = fp.bounding_radius + peer.footprint.bounding_radius + margin + step
            for q in [here, *poses[: k + 1]]:
                if _dist(a, q) > reach:
                    continue  # out of reach of this whole move: skip the per-pose checks
                if not any(overlap(fp, p, peer.footprint, q, margin) for p in path):
                    continue
                # Already too close: moving away is allowed, closing in is not.
                if overlap(fp, a, peer.footprint, q, margin) and _dist(b, q) > _dist(a, q):
                    continue
                return Conflict(peer.robot_id, cand.t, (b[0] + q[0]) / 2, (b[1] + q[1]) / 2, True)
        return None

    def _peer(self, robot_id: str) -> Peer:
        peer = self.peers.get(robot_id)
        if peer is None:
            rc = next((r for r in self.config.robots if r.robot_id == robot_id), None)
            rc = rc or RobotConfig(robot_id=robot_id, start=Pose2D(x=0.0, y=0.0))
            peer = self.peers[robot_id] = Peer(robot_id, rc.footprint, rc.kinematics,
                                               rc.priority)
        return peer

    def _plan_id(self) -> str | None:
        plan = self.motion.plan
        return plan.plan_id if plan else None

    def _revision(self) -> int | None:
        plan = self.motion.plan
        return plan.revision if plan else None

    def _conflict_msg(self, c: Conflict) -> ConflictMsg:
        return ConflictMsg(robots=[self.robot_id, c.other], x=c.x, y=c.y, t=max(c.t, 0.0))

    def _event(self, kind: EventKind, t: float, **fields: object) -> RobotEvent:
        return RobotEvent(robot_id=self.robot_id, kind=kind, stamp=max(t, 0.0),
                          **fields)  # type: ignore[arg-type]

    def _task_events(self, mevents: list[MotionEvent]) -> list[RobotEvent]:
        out = []
        for e in mevents:
            key = (e.task.order_id, e.task.task_id, EventKind(e.kind))
            if key not in self._reported:
                self._reported.add(key)
                out.append(self._task_event(e))
                if key[2] == EventKind.TASK_DONE:
                    self.completions.add(key[0], key[1], self._arrival(e), e.t)
        return out

    def _arrival(self, e: MotionEvent) -> float:
        """When the robot reached the task's stop (the plan's time for it, at the latest)."""
        wps = self.motion.route.plan.waypoints if self.motion.route.plan else []
        k = e.task.waypoint_index
        return min(e.t, wps[k].t) if k < len(wps) else e.t

    def _task_event(self, e: MotionEvent) -> RobotEvent:
        return self._event(EventKind(e.kind), e.t, task_id=e.task.task_id,
                           order_id=e.task.order_id, plan_id=self._plan_id(),
                           revision=self._revision())


class Completions:
    """What this agent incarnation finished, repeated in its state until acknowledged.

    `seq` counts completions from 1; a plan's `done_ack` names the highest one the
    dispatcher has applied, and only later ones stay listed. `finished` remembers
    every task done (bounded) so a plan that brings one back is not served twice."""

    KEEP = 4096

    def __init__(self, incarnation: str) -> None:
        self.incarnation = incarnation
        self.seq = 0
        self._listed: deque[DoneTask] = deque(maxlen=MAX_DONE_LISTED)
        self._finished: dict[tuple[str, str], None] = {}

    def add(self, order_id: str, task_id: str, arrived_at: float, done_at: float) -> None:
        self.seq += 1
        self._listed.append(DoneTask(order_id=order_id, task_id=task_id, seq=self.seq,
                                     arrived_at=max(arrived_at, 0.0), done_at=max(done_at, 0.0)))
        self._finished[(order_id, task_id)] = None
        while len(self._finished) > self.KEEP:
            self._finished.pop(next(iter(self._finished)))

    def acknowledge(self, ack: DoneAck | None) -> None:
        if ack is None or ack.incarnation != self.incarnation:
            return
        while self._listed and self._listed[0].seq <= ack.seq:
            self._listed.popleft()

    def finished(self, key: tuple[str, str]) -> bool:
        return key in self._finished

    def unacknowledged(self) -> list[DoneTask]:
        return list(self._listed)


def _dist(a: PoseT, b: PoseT) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def _wrap(a: float) -> float:
    """The heading to report: a heading already in (-pi, pi] goes out as it is (the
    plan's own bits; wrap_angle's arithmetic would move it by up to an ulp of pi)."""
    return a if -math.pi < a <= math.pi else wrap_angle(a)


__all__ = ["AgentCore", "Completions", "Peer", "TickOutput"]
