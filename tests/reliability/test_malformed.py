"""Bad input on the robot keys: agents refuse bad plans, the dispatcher shrugs off bad reports.

Intake garbage (orders/submit) is covered by test_fuzz_intake.py; here the
other direction: what a confused or hostile peer can put on `robots/<id>/plan`,
`robots/<id>/state` and `robots/<id>/events`.
"""

from __future__ import annotations

import json
import math
import threading
import time
from pathlib import Path

import pytest
import zenoh

from fleetbus import open_session
from schemas.config import FleetConfig, Kinematics, RobotConfig
from schemas.fleet import FleetClock
from schemas.keys import FleetKeys
from schemas.orders import OrderState
from schemas.robot import EventKind, Plan, Pose2D, RobotEvent, RobotMode, RobotState
from schemas.transport import SessionSettings
from tests.procs import spawn, stop, wait_for
from tests.reliability.harness import KEYS as FLEET_KEYS
from tests.reliability.harness import fleet, order
from tests.robot_agent.helpers import timed_plan

pytestmark = pytest.mark.e2e

SPEED = 10.0
BIG = 9 * 1024 * 1024  # past every message's payload limit


def _bad_plans(good: Plan) -> list[tuple[str, bytes]]:
    """(what, payload) pairs that must each be refused with a plan_rejected event."""
    doc = json.loads(good.to_bytes())

    def variant(rev: int, **change: object) -> bytes:
        return json.dumps({**doc, "revision": rev, **change}, separators=(",", ":")).encode()

    wps = doc["waypoints"]
    backwards = [dict(wps[0], t=wps[0]["t"] + 50.0), *wps[1:]]
    return [
        ("empty", b""),
        ("binary", b"\xff\xfe\x00garbage"),
        ("truncated", good.to_bytes()[:40]),
        ("a JSON list", b"[1, 2, 3]"),
        ("missing waypoints", variant(11, waypoints=None)),
        ("extra field", variant(12, colour="red")),
        ("time runs backwards", variant(13, waypoints=backwards)),
        ("task past the end", variant(14, tasks=[{
            "task_id": "t", "order_id": "o", "waypoint_index": 99,
            "window": {"earliest": 0, "latest": 10}}])),
        ("NaN coordinate", variant(15).replace(b'"x":2.0', b'"x":NaN', 1)),
        ("for another robot", variant(16, robot_id="r2")),
        ("starts 10 m away", variant(17, waypoints=[dict(w, x=w["x"] + 10.0) for w in wps])),
        ("too large", b'{"robot_id": "r1", "pad": "' + b"x" * BIG + b'"}'),
    ]


def test_agent_refuses_malformed_plans_then_follows_a_good_one(router: str,
                                                               tmp_path: Path) -> None:
    """Twelve kinds of bad plan each get a plan_rejected event with a reason; the agent stays
    up and then drives a good plan to its end."""
    fleet_name = "malformed"
    keys = FleetKeys(fleet_name)
    kin = Kinematics()
    cfg = FleetConfig(fleet=fleet_name, speed=SPEED,
                      robots=[RobotConfig(robot_id="r1", start=Pose2D(x=2.0, y=5.0))])
    cfg_path = tmp_path / "fleet.json"
    cfg_path.write_text(cfg.model_dump_json())
    epoch = time.time()
    clock = FleetClock(epoch=epoch, speed=SPEED)
    events: list[RobotEvent] = []
    states: list[RobotState] = []
    lock = threading.Lock()

    def on_event(s: object) -> None:
        with lock:
            events.append(RobotEvent.from_bytes(s.payload.to_bytes()))  # type: ignore[attr-defined]

    def on_state(s: object) -> None:
        with lock:
            states.append(RobotState.from_bytes(s.payload.to_bytes()))  # type: ignore[attr-defined]

    def rejected() -> list[RobotEvent]:
        with lock:
            return [e for e in events if e.kind == EventKind.PLAN_REJECTED]

    agent = spawn(["agent", "--id", "r1", "--config", str(cfg_path), "--connect", router,
                   "--epoch", repr(epoch), "--speed", repr(SPEED)], tmp_path / "agent.log")
    try:
        with open_session(SessionSettings(connect=(router,))) as s:
            subs = [s.declare_subscriber(keys.robot_events("r1"), on_event),
                    s.declare_subscriber(keys.robot_state("r1"), on_state)]
            # BLOCK, not the default DROP: on a busy machine zenoh may drop the 9 MB sample
            # under congestion, and the agent can refuse only what reaches it.
            pub = s.declare_publisher(keys.robot_plan("r1"),
                                      congestion_control=zenoh.CongestionControl.BLOCK)
            wait_for(lambda: bool(states) and pub.matching_status.matching, 20,
                     "the agent's states and its plan subscription")
            good = timed_plan("r1", [(2.0, 5.0), (6.0, 5.0)], 0.0, clock.now() + 1.0, kin,
                              plan_id="r1", revision=20)
            bad = _bad_plans(good)
            for _, payload in bad:
                pub.put(payload)
            wait_for(lambda: len(rejected()) >= len(bad), 10,
                     f"{len(bad)} plan_rejected events")
            time.sleep(0.3)  # nothing more should come
            refusals = rejected()
            assert len(refusals) == len(bad), [e.reason for e in refusals]
            assert all(e.reason and len(e.reason) > 10 for e in refusals), refusals
            reasons = " | ".join(e.reason or "" for e in refusals)
            for word in ("malformed", "robot 'r2'", "from the robot"):
                assert word in reasons, reasons
            assert agent.poll() is None

            pub.put(good.to_bytes())

            def arrived() -> bool:
                with lock:
                    last = states[-1]
                return math.hypot(last.pose.x - 6.0, last.pose.y - 5.0) < 0.05 \
                    and last.mode == RobotMode.IDLE and last.revision == 20
            wait_for(arrived, 20, "the agent to drive the good plan to (6, 5)")
            with lock:
                accepted = [e for e in events if e.kind == EventKind.PLAN_ACCEPTED]
            assert [e.revision for e in accepted] == [20]
            for sub in subs:
                sub.undeclare()
            pub.undeclare()
    finally:
        code = stop(agent)
    assert code == 0, (tmp_path / "agent.log").read_text()[-3000:]


def _bad_reports() -> list[tuple[str, bytes]]:
    """(key, payload) a confused peer might publish where states and events go."""
    k = FLEET_KEYS
    st = RobotState(stamp=1.0, robot_id="r1", pose=Pose2D(x=1.0, y=1.0), speed=0.0,
                    mode=RobotMode.IDLE)
    ev = RobotEvent(stamp=1.0, robot_id="r1", kind=EventKind.TASK_DONE, order_id="x",
                    task_id="y")
    st_doc, ev_doc = json.loads(st.to_bytes()), json.loads(ev.to_bytes())
    out: list[tuple[str, bytes]] = []
    for key in (k.robot_state("r1"), k.robot_events("r1"), k.robot_state("ghost"),
                k.robot_events("ghost")):
        out += [(key, b""), (key, b"\x00\xff\xfe"), (key, b"{" * 5000), (key, b"[]"),
                (key, b"null"), (key, b'"text"')]
    s, e = k.robot_state("r1"), k.robot_events("r1")
    out += [
        (s, json.dumps({**st_doc, "robot_id": "r2"}).encode()),  # another robot's name
        (s, json.dumps({**st_doc, "pose": {"x": "far", "y": 0}}).encode()),
        (s, st.to_bytes().replace(b'"x":1.0', b'"x":NaN')),
        (s, json.dumps({**st_doc, "mode": "dancing"}).encode()),
        (s, json.dumps({**st_doc, "waypoint_index": -3}).encode()),
        (s, json.dumps({**st_doc, "revision": 10**6}).encode()),  # a revision never sent
        (e, json.dumps({**ev_doc, "kind": "exploded"}).encode()),
        (e, json.dumps({**ev_doc, "order_id": None, "task_id": None}).encode()),
        (e, ev.to_bytes()),  # a task_done for an order nobody submitted
        (e, json.dumps({**ev_doc, "robot_id": "r2"}).encode()),
        (e, json.dumps({**ev_doc, "kind": "replan_requested", "revision": -1}).encode()),
    ]
    return out


def test_dispatcher_shrugs_off_malformed_states_and_events(tmp_path: Path) -> None:
    """Garbage on robots/*/state and robots/*/events (many times over): the dispatcher stays
    up, keeps the robot alive, accepts an order and completes it."""
    with fleet(tmp_path, 1, SPEED) as f:
        bad = _bad_reports()
        with open_session(SessionSettings(connect=(f.endpoint,))) as s:
            for _ in range(5):
                for key, payload in bad:
                    s.put(key, payload)
            for key in (FLEET_KEYS.robot_state("r1"), FLEET_KEYS.robot_events("r1")):
                s.put(key, b"x" * BIG)
        st = f.client.submit_and_wait(order("after", "s06"), timeout=40.0)
        assert st.state == OrderState.COMPLETED, st
        fs = f.client.fleet_status()
        assert [(r.robot_id, r.alive) for r in fs.robots] == [("r1", True)]
        assert f.dispatcher is not None and f.dispatcher.poll() is None
        assert "internal error" not in (tmp_path / "dispatcher.log").read_text()
