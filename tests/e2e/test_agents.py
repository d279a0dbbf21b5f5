"""Real agent processes over a real router: head-on yield and replan, liveliness, late join."""

from __future__ import annotations

import math
import signal
import subprocess
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from fleetbus import open_session
from schemas.config import AgentConfig, FleetConfig, RobotConfig
from schemas.fleet import FleetClock, FleetStatus
from schemas.keys import FleetKeys, parse_key
from schemas.robot import EventKind, Plan, Pose2D, RobotEvent, RobotMode, RobotState
from schemas.transport import LEASE_MS, SessionSettings
from tests.e2e.traffic import pose_at
from tests.procs import spawn, stop, wait_for
from tests.robot_agent.geometry import footprints_overlap
from tests.robot_agent.helpers import timed_plan

pytestmark = pytest.mark.e2e

SPEED = 10.0
FLEET = "agente2e"
KEYS = FleetKeys(FLEET)
# A frozen process's token drops a lease (LEASE_MS, wall) after its last keep-alive; a
# killed or crashed one's at once (the router sees its socket close). Allowed for each:
# the lease plus 1 s wall for the router's lease check and the delivery to the watcher on
# a loaded machine. Measured in fleet time, so the wall allowance times the speed factor.
TOKEN_DROP_FLEET_S = (LEASE_MS / 1000 + 1.0) * SPEED
# Wall seconds the agents may take to start (imports, session, first state) on a loaded
# 2-core machine before r3's injected crash; seen: 3-6 s with two busy loops running.
STARTUP_WALL_S = 12.0


def _config(tmp_path: Path) -> Path:
    cfg = FleetConfig(
        fleet=FLEET, speed=SPEED, agent=AgentConfig(blocked_replan_s=1.0),
        robots=[RobotConfig(robot_id="r1", start=Pose2D(x=2.0, y=5.0), priority=0),
                RobotConfig(robot_id="r2", start=Pose2D(x=14.0, y=5.0, theta=math.pi),
                            priority=5),
                RobotConfig(robot_id="r3", start=Pose2D(x=2.0, y=9.0))])
    path = tmp_path / "fleet.json"
    path.write_text(cfg.model_dump_json())
    return path


class Watcher:
    """A test-side client: records states, events and token changes (unix receive times)."""

    def __init__(self, session) -> None:  # type: ignore[no-untyped-def]
        import zenoh
        import zenoh.ext

        self.lock = threading.Lock()
        self.states: list[RobotState] = []
        self.events: list[RobotEvent] = []
        self.alive: dict[str, bool] = {}
        self.dropped_at: dict[str, float] = {}
        self.session = session
        self.publishers: dict[str, object] = {}

        def on_state(s: zenoh.Sample) -> None:
            msg = RobotState.from_bytes(s.payload.to_bytes())
            with self.lock:
                self.states.append(msg)

        def on_event(s: zenoh.Sample) -> None:
            msg = RobotEvent.from_bytes(s.payload.to_bytes())
            with self.lock:
                self.events.append(msg)

        def on_token(s: zenoh.Sample) -> None:
            parsed = parse_key(str(s.key_expr))
            assert parsed is not None and parsed.entity is not None
            with self.lock:
                up = s.kind == zenoh.SampleKind.PUT
                self.alive[parsed.entity] = up
                if not up:
                    self.dropped_at[parsed.entity] = time.time()

        self.subs = [
            session.declare_subscriber(KEYS.robot_state("*"), on_state),
            session.declare_subscriber(KEYS.robot_events("*"), on_event),
            session.liveliness().declare_subscriber(KEYS.robot_alive("*"), on_token,
                                                    history=True),
        ]
        self._zext = zenoh.ext

    def publish_plan(self, plan: Plan) -> None:
        """Publish as the dispatcher does: an advanced publisher with a one-sample cache."""
        pub = self.publishers.get(plan.robot_id)
        if pub is None:
            pub = self.publishers[plan.robot_id] = self._zext.declare_advanced_publisher(
                self.session, KEYS.robot_plan(plan.robot_id),
                cache=self._zext.CacheConfig(max_samples=1), publisher_detection=True,
                sample_miss_detection=self._zext.MissDetectionConfig(heartbeat=0.5))
        pub.put(plan.to_bytes())  # type: ignore[attr-defined]

    def kinds(self, robot_id: str) -> list[EventKind]:
        with self.lock:
            return [e.kind for e in self.events if e.robot_id == robot_id]

    def has_state(self, robot_id: str) -> bool:
        with self.lock:
            return any(s.robot_id == robot_id for s in self.states)

    def close(self) -> None:
        for ent in [*self.publishers.values(), *self.subs]:
            ent.undeclare()  # type: ignore[attr-defined]


@contextmanager
def _watcher(router: str) -> Iterator[Watcher]:
    with open_session(SessionSettings(connect=(router,))) as session:
        w = Watcher(session)
        try:
            yield w
        finally:
            w.close()


def _agent(robot_id: str, cfg: Path, router: str, epoch: float | None, tmp_path: Path,
           *extra: str) -> subprocess.Popen[bytes]:
    """An agent process; with `epoch` None it takes the clock from fleet/status."""
    clock = ["--epoch", repr(epoch), "--speed", repr(SPEED)] if epoch is not None else []
    return spawn(["agent", "--id", robot_id, "--config", str(cfg), "--connect", router,
                  *clock, *extra], tmp_path / f"agent-{robot_id}.log")


def test_head_on_agents_yield_request_replan_and_never_overlap(router: str,
                                                               tmp_path: Path) -> None:
    """Two agents head-on in one corridor: r1 yields, both ask for a replan, no overlap ever."""
    cfg_path = _config(tmp_path)
    cfg = FleetConfig.model_validate_json(cfg_path.read_text())
    epoch = time.time()
    clock = FleetClock(epoch=epoch, speed=SPEED)
    with _watcher(router) as w:
        procs = [_agent(r, cfg_path, router, epoch, tmp_path) for r in ("r1", "r2")]
        try:
            wait_for(lambda: w.has_state("r1") and w.has_state("r2"), 20, "both agents' states")
            t0 = clock.now() + 10.0  # 1 s wall: both hold at wp0 until then
            kin = cfg.robot("r1").kinematics
            w.publish_plan(timed_plan("r1", [(2.0, 5.0), (14.0, 5.0)], 0.0, t0, kin))
            w.publish_plan(timed_plan("r2", [(14.0, 5.0), (2.0, 5.0)], math.pi, t0, kin))
            wait_for(lambda: EventKind.REPLAN_REQUESTED in w.kinds("r1")
                     and EventKind.REPLAN_REQUESTED in w.kinds("r2"), 20,
                     "replan requests from both robots")
            time.sleep(0.2)
        finally:
            # SIGINT for one, SIGTERM for the other: both are a clean stop.
            codes = [stop(procs[0], signal.SIGINT), stop(procs[1], signal.SIGTERM)]
        assert codes == [0, 0]
        wait_for(lambda: w.alive.get("r1") is False and w.alive.get("r2") is False, 5,
                 "tokens dropped after a clean stop")
        with w.lock:
            states = sorted(w.states, key=lambda s: s.stamp)
            events = list(w.events)

    for r in ("r1", "r2"):
        assert EventKind.PLAN_ACCEPTED in [e.kind for e in events if e.robot_id == r]
        assert EventKind.CONFLICT_DETECTED in [e.kind for e in events if e.robot_id == r]
    replan = next(e for e in events if e.kind == EventKind.REPLAN_REQUESTED)
    assert replan.conflict is not None and set(replan.conflict.robots) == {"r1", "r2"}
    assert 2.0 < replan.conflict.x < 14.0 and replan.conflict.t >= t0
    blocked = [s for s in states if s.mode == RobotMode.BLOCKED]
    assert blocked[0].robot_id == "r1"  # the lower (priority, id) yields first
    # Independent geometry: at every reported stamp of one robot, the other's
    # interpolated footprint is clear of it (separating axes, not fcl).
    by_robot = {r: [s for s in states if s.robot_id == r] for r in ("r1", "r2")}
    fp = cfg.robot("r1").footprint
    checked, min_gap = 0, math.inf
    for a, b in (("r1", "r2"), ("r2", "r1")):
        for s in by_robot[a]:
            other = pose_at(by_robot[b], s.stamp)
            if other is None:
                continue
            mine = (s.pose.x, s.pose.y, s.pose.theta)
            assert not footprints_overlap(fp, mine, fp, other), (s, other)
            min_gap = min(min_gap, math.hypot(mine[0] - other[0], mine[1] - other[1]))
            checked += 1
    print(f"head-on: {checked} pairwise checks, closest centres {min_gap:.2f} m")
    assert checked > 50 and min_gap > fp.length
    moved = [s for s in by_robot["r1"] if s.pose.x > 3.0]
    assert moved, "r1 never drove towards r2"


def test_tokens_vanish_for_frozen_killed_and_crashed_agents(router: str,
                                                             tmp_path: Path) -> None:
    """A late joiner gets its cached plan; a malformed plan is refused; an agent without
    --epoch takes the fleet/status clock; SIGSTOP, SIGKILL and a crash drop tokens within
    TOKEN_DROP_FLEET_S (a lease plus 1 s wall, in fleet time)."""
    cfg_path = _config(tmp_path)
    cfg = FleetConfig.model_validate_json(cfg_path.read_text())
    epoch = time.time()
    clock = FleetClock(epoch=epoch, speed=SPEED)
    kin = cfg.robot("r1").kinematics
    with _watcher(router) as w:
        # Published before r1 exists: the advanced publisher's cache serves the late joiner.
        w.publish_plan(timed_plan("r1", [(2.0, 5.0), (4.0, 5.0)], 0.0, clock.now() + 5.0, kin))
        crash_at = clock.now() + STARTUP_WALL_S * SPEED  # after start-up, in fleet time
        procs = {"r1": _agent("r1", cfg_path, router, epoch, tmp_path),
                 "r2": _agent("r2", cfg_path, router, epoch, tmp_path),
                 "r3": _agent("r3", cfg_path, router, None, tmp_path,
                              "--faults", f"crash={crash_at:.3f},drop_state=0.2")}
        status = FleetStatus(fleet=FLEET, clock=clock).to_bytes()

        def r3_ticking() -> bool:
            w.session.put(KEYS.fleet_status(), status)  # stands in for the dispatcher
            return w.has_state("r3")

        try:
            wait_for(lambda: all(w.alive.get(r) for r in procs), 20, "three tokens")
            wait_for(r3_ticking, 10, "r3 to take the clock from fleet/status", period=0.2)
            assert clock.now() < crash_at, "agents took longer than STARTUP_WALL_S to start"
            wait_for(lambda: EventKind.PLAN_ACCEPTED in w.kinds("r1"), 10,
                     "r1 to accept the cached plan")
            w.session.put(KEYS.robot_plan("r1"), b'{"robot_id": "r1", "plan_id": 7}')
            wait_for(lambda: EventKind.PLAN_REJECTED in w.kinds("r1"), 10,
                     "r1 to refuse the malformed plan")
            rejected = next(e for e in w.events if e.kind == EventKind.PLAN_REJECTED)
            assert "malformed plan" in (rejected.reason or "")
            assert "plan_id" in (rejected.reason or "")
            n = len(w.states)
            wait_for(lambda: any(s.robot_id == "r1" for s in w.states[n:]), 5,
                     "r1 still publishing after the bad plan")

            def fleet_at(unix: float) -> float:
                return (unix - epoch) * SPEED

            t_stop = clock.now()
            procs["r1"].send_signal(signal.SIGSTOP)
            t_kill = clock.now()
            procs["r2"].send_signal(signal.SIGKILL)
            wait_for(lambda: w.alive.get("r1") is False and w.alive.get("r2") is False,
                     2 * TOKEN_DROP_FLEET_S / SPEED, "frozen and killed tokens to drop")
            frozen_s = fleet_at(w.dropped_at["r1"]) - t_stop
            killed_s = fleet_at(w.dropped_at["r2"]) - t_kill
            wait_for(lambda: w.alive.get("r3") is False, STARTUP_WALL_S + 5,
                     "crashed agent's token to drop")
            assert procs["r3"].wait(5) == 3
            crashed_s = fleet_at(w.dropped_at["r3"]) - crash_at
            print(f"token drop (fleet s, x{SPEED:g}): frozen {frozen_s:.2f}, killed "
                  f"{killed_s:.2f}, crashed {crashed_s:.2f}; allowed {TOKEN_DROP_FLEET_S:g}")
            assert frozen_s <= TOKEN_DROP_FLEET_S, frozen_s
            assert killed_s <= TOKEN_DROP_FLEET_S, killed_s
            assert crashed_s <= TOKEN_DROP_FLEET_S, crashed_s
            assert EventKind.FAULT in w.kinds("r3")
        finally:
            procs["r1"].send_signal(signal.SIGCONT)
            for p in procs.values():
                stop(p, signal.SIGKILL if p is procs["r1"] else signal.SIGINT)
