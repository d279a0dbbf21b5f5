"""The recorder as a real process beside a real router: every publication ends up in the file."""

from __future__ import annotations

import signal
import time
from collections import Counter
from pathlib import Path

import pytest
import zenoh

from antfleet.cli import main
from fleetlog.reader import RunReader
from fleetlog.record import RAW_ENCODING, LivelinessChange
from schemas.robot import Pose2D, RobotMode, RobotState
from schemas.transport import SessionSettings, open_session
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


def publishers(session: zenoh.Session, keys: list[str]) -> dict[str, zenoh.Publisher]:
    pubs = {k: session.declare_publisher(k, congestion_control=zenoh.CongestionControl.BLOCK)
            for k in keys}
    # Publish only once the recorder's subscription has reached each publisher.
    wait_for(lambda: all(p.matching_status.matching for p in pubs.values()), 10,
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
            token = s.liveliness().declare_token(KEYS.robot_alive("r9"))
            time.sleep(0.3)
            token.undeclare()
            time.sleep(1.0)  # let the last samples cross the router
    finally:
        rc = stop(proc, signal.SIGINT)
    assert rc == 0, log.read_text()
    with RunReader(out) as r:
        assert r.indexed  # summary and footer were written on SIGINT
        recorded = Counter(e.topic for e in r.entries("antfleet/**"))
        typed = [(e.topic, m) for e, m in r.messages()]
        raw = [e.data for e in r.entries(unknown) if e.encoding == RAW_ENCODING]
        alive = [m for _, m in r.messages("robots/r9/alive")]
    published[KEYS.robot_alive("r9")] = 2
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
            time.sleep(1.5)  # several flush periods: everything received is on disk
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
