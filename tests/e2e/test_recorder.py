"""The recorder as a real process beside a real router: every publication ends up in the file."""

from __future__ import annotations

import signal
import time
from collections import Counter
from pathlib import Path

import pytest
import zenoh

from antfleet.cli import main
from fleetbus import open_session
from fleetlog.errors import LogFormatError
from fleetlog.reader import RunReader
from fleetlog.record import RAW_ENCODING, LivelinessChange
from schemas.robot import Pose2D, RobotMode, RobotState
from schemas.transport import SessionSettings
from tests.fleetlog.samples import FLEET, KEYS, every_message
from tests.procs import spawn, stop, wait_for

pytestmark = pytest.mark.e2e
ROUNDS = 25


def start_recorder(router: str, out: Path, log: Path):  # type: ignore[no-untyped-def]
    proc = spawn(["record", "--out", str(out), "--connect", router, "--fleet", FLEET,
                  "--flush", "0.2"], log)
    wait_for(lambda: "recording antfleet/" in log.read_text(errors="replace"), 15,
             "the recorder to subscribe")
    return proc


def on_disk(out: Path, pattern: str = "antfleet/**") -> Counter[str]:
    """Messages per topic in the recorder's file, read as it is being written (what it has
    flushed so far). Empty while not even the file's header has been flushed."""
    try:
        with RunReader(out) as r:
            return Counter(e.topic for e in r.entries(pattern))
    except LogFormatError:
        return Counter()


def publishers(session: zenoh.Session, keys: list[str]) -> dict[str, zenoh.Publisher]:
    pubs = {k: session.declare_publisher(k, congestion_control=zenoh.CongestionControl.BLOCK)
            for k in keys}
    # Publish only once the recorder's subscription has reached each publisher.
    wait_for(lambda: all(p.matching_status.matching  # type: ignore[attr-defined]
                         for p in pubs.values()), 10,
             "publishers to match the recorder's subscriber")
    return pubs


def test_recorder_records_every_published_message(router: str, tmp_path: Path) -> None:
    """Count published == count recorded per topic, payloads equal; SIGINT finalises the file."""
    out, log = tmp_path / "run.mcap", tmp_path / "recorder.log"
    proc = start_recorder(router, out, log)
    msgs = every_message()
    unknown = f"{KEYS.prefix}/custom/thing"
    published: Counter[str] = Counter()
    try:
        with open_session(SessionSettings(connect=(router,))) as s:
            pubs = publishers(s, [k for k, _ in msgs] + [unknown])
            for _ in range(ROUNDS):
                for key, m in msgs:
                    pubs[key].put(m.to_bytes())
                    published[key] += 1
                pubs[unknown].put(b'{"x": 1}')
                pubs[unknown].put(b"\x00\x01 not json")
                published[unknown] += 2
            alive_key = KEYS.robot_alive("r9")
            token = s.liveliness().declare_token(alive_key)
            # The recorder has the token's appearance before it goes (not a fixed sleep).
            wait_for(lambda: on_disk(out, alive_key)[alive_key] == 1, 20,
                     "the recorder to write the token's appearance")
            token.undeclare()
            published[alive_key] = 2
            # Stop once everything published is on disk: how soon the recorder gets and
            # flushes it is wall time (a benchmark's number); that it gets all of it is not.
            wait_for(lambda: on_disk(out) == published, 20,
                     "the recorder to write every published message")
    finally:
        rc = stop(proc, signal.SIGINT)
    assert rc == 0, log.read_text()
    with RunReader(out) as r:
        assert r.indexed  # summary and footer were written on SIGINT
        recorded = Counter(e.topic for e in r.entries("antfleet/**"))
        typed = [(e.topic, m) for e, m in r.messages()]
        raw = [e.data for e in r.entries(unknown) if e.encoding == RAW_ENCODING]
        alive = [m for _, m in r.messages("robots/r9/alive", model=LivelinessChange)]
    assert recorded == published
    assert all(pair in typed for pair in msgs)
    assert raw == [b"\x00\x01 not json"] * ROUNDS
    assert [a.alive for a in alive] == [True, False] and isinstance(alive[0], LivelinessChange)
    assert "recorded" in log.read_text()


def test_sigkilled_recorder_file_recovers(router: str, tmp_path: Path) -> None:
    """After SIGKILL the file has no footer; `antfleet log recover` rewrites all flushed data."""
    out, log = tmp_path / "run.mcap", tmp_path / "recorder.log"
    proc = start_recorder(router, out, log)
    states = [RobotState(stamp=i * 0.1, robot_id="r1", pose=Pose2D(x=i * 0.01, y=0.0),
                         speed=0.1, mode=RobotMode.MOVING) for i in range(300)]
    try:
        with open_session(SessionSettings(connect=(router,))) as s:
            pub = publishers(s, [KEYS.robot_state("r1")])[KEYS.robot_state("r1")]
            for st in states:
                pub.put(st.to_bytes())
            key = KEYS.robot_state("r1")
            wait_for(lambda: on_disk(out, key)[key] == len(states), 20,
                     "the recorder to flush every state")  # then kill it
    finally:
        stop(proc, signal.SIGKILL)
    with RunReader(out) as r:
        assert not r.indexed
        assert [m for _, m in r.messages(model=RobotState)] == states
    fixed = tmp_path / "fixed.mcap"
    assert main(["log", "recover", str(out), str(fixed)]) == 0
    with RunReader(fixed) as r:
        assert r.indexed
        assert [m for _, m in r.messages(model=RobotState)] == states
    assert main(["log", "info", str(fixed)]) == 0


def test_recorder_beside_real_agents_matches_a_live_subscriber_and_analyses(
        router: str, tmp_path: Path) -> None:
    """Two real agents; r1 drives an L plan. The file holds exactly what a live subscriber
    saw on every data key, and its analysis gives the L's length and single turn."""
    import math

    import zenoh.ext

    from fleetlog.analyze import analyze_file
    from schemas.config import FleetConfig, RobotConfig
    from schemas.fleet import FleetClock
    from tests.robot_agent.helpers import timed_plan

    speed = 10.0
    cfg = FleetConfig(fleet=FLEET, speed=speed, robots=[
        RobotConfig(robot_id="r1", start=Pose2D(x=2.0, y=5.0)),
        RobotConfig(robot_id="r2", start=Pose2D(x=14.0, y=5.0, theta=math.pi))])
    cfg_path = tmp_path / "fleet.json"
    cfg_path.write_text(cfg.model_dump_json())
    epoch = time.time()
    clock_args = ["--epoch", repr(epoch), "--speed", repr(speed)]
    out, log = tmp_path / "run.mcap", tmp_path / "recorder.log"
    rec = spawn(["record", "--out", str(out), "--connect", router, "--config", str(cfg_path),
                 *clock_args], log)
    seen: Counter[str] = Counter()
    last: dict[str, RobotState] = {}

    def on_sample(s: zenoh.Sample) -> None:
        seen[str(s.key_expr)] += 1
        if str(s.key_expr).endswith("/state"):
            st = RobotState.from_bytes(s.payload.to_bytes())
            last[st.robot_id] = st

    agents = []
    try:
        wait_for(lambda: "recording antfleet/" in log.read_text(errors="replace"), 15,
                 "the recorder to subscribe")
        with open_session(SessionSettings(connect=(router,))) as s:
            sub = s.declare_subscriber(KEYS.all(), on_sample)
            time.sleep(0.3)  # our subscription and the recorder's reach the router first
            agents = [spawn(["agent", "--id", r, "--config", str(cfg_path), "--connect", router,
                             *clock_args], tmp_path / f"agent-{r}.log") for r in ("r1", "r2")]
            wait_for(lambda: {"r1", "r2"} <= set(last), 30, "both agents' states")
            plan = timed_plan("r1", [(2.0, 5.0), (6.0, 5.0), (6.0, 8.0)], 0.0,
                              FleetClock(epoch=epoch, speed=speed).now() + 2.0,
                              cfg.robot("r1").kinematics)
            pub = zenoh.ext.declare_advanced_publisher(
                s, KEYS.robot_plan("r1"), cache=zenoh.ext.CacheConfig(max_samples=1))
            pub.put(plan.to_bytes())
            wait_for(lambda: last["r1"].pose.y > 7.99 and last["r1"].speed == 0.0, 30,
                     "r1 to finish the L")
            for a in agents:
                assert stop(a, signal.SIGINT) == 0

            def data_on_disk() -> Counter[str]:
                return Counter({k: n for k, n in on_disk(out).items()
                                if not k.endswith("/alive")})
            # The agents are gone: wait for their last samples to reach both subscribers
            # (ours and the recorder's file) rather than sleeping a guessed wall time.
            wait_for(lambda: data_on_disk() == Counter(dict(seen)), 20,
                     "the recorder's file to match the live subscriber")
            pub.undeclare()
            sub.undeclare()
            counted = Counter(seen)
    finally:
        for a in agents:
            stop(a, signal.SIGKILL)
        assert stop(rec, signal.SIGTERM) == 0, log.read_text()
    with RunReader(out) as r:
        recorded = Counter(e.topic for e in r.entries("antfleet/**")
                           if not e.topic.endswith("/alive"))
        alive = Counter(e.topic for e in r.entries("robots/*/alive"))
    assert recorded == counted and counted[KEYS.robot_state("r1")] > 20
    assert alive == {KEYS.robot_alive("r1"): 2, KEYS.robot_alive("r2"): 2}  # up, then down
    result = analyze_file(out)
    assert result.robots["r1"].distance_m == pytest.approx(7.0, abs=0.02)
    assert result.robots["r1"].turns == 1 and result.robots["r2"].distance_m < 0.01
    assert result.robots["r1"].plans == 1
    assert result.clearance is not None and result.clearance.distance > 4.0
