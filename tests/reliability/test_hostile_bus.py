"""Hostile input on every key the fleet reads: router, dispatcher, agents and recorder stay up,
the MCAP reads back with the plain mcap library, and an order submitted afterwards completes."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from antfleet.demo import status_probe
from antfleet.fleetconf import effective_config, write_config
from antfleet.launcher import FleetProcesses, LaunchPlan, free_tcp_endpoint
from antfleet.readiness import wait_fleet_ready
from dispatcher.client import FleetClient
from fleetbus import open_session
from schemas.keys import FleetKeys
from schemas.orders import Order, TaskSpec, TimeWindow
from schemas.robot import Plan, Pose2D, RobotMode, RobotState, Waypoint
from schemas.transport import SessionSettings

pytestmark = pytest.mark.e2e

SPEED = 10.0


def hostile_payloads() -> dict[str, bytes]:
    """The hostile kinds of issue 15, each as raw bytes."""
    huge_plan = Plan(robot_id="r1", plan_id="evil", revision=10**9, waypoints=[
        Waypoint(x=0.1 * i, y=1.0, theta=0.0, t=float(i)) for i in range(4000)])
    return {
        "nested 3,000 deep": b"[" * 3000 + b"]" * 3000,
        "100 kB of {": b"{" * 100_000,
        "invalid UTF-8": b"\xff\xfe\xfd\xfc" * 8,
        "[1e999]": b"[1e999]",
        "oversized plan (300 kB)": huge_plan.to_bytes() + b" " * 50_000,
        "6,000 waypoints": json.dumps({**json.loads(huge_plan.model_dump_json()), "waypoints": [
            {"x": 0.0, "y": 0.0, "theta": 0.0, "t": float(i)} for i in range(6000)]}).encode(),
    }


def _spoofed_state(stamp: float) -> bytes:
    """r2's key carrying a state that claims to be r1, far from where r1 is."""
    return RobotState(stamp=stamp, robot_id="r1", pose=Pose2D(x=19.0, y=19.0), speed=0.0,
                      mode=RobotMode.IDLE).to_bytes()


def test_hostile_payloads_on_every_key_leave_the_fleet_serving(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    cfg = effective_config(None, 2, SPEED)
    run = tmp_path / "run"
    mcap = tmp_path / "hostile.mcap"
    plan = LaunchPlan(config=cfg, config_path=write_config(cfg, run), run_dir=run,
                      endpoint=free_tcp_endpoint(), embedded_router=True, record=mcap)
    fleet = FleetProcesses(plan)
    fleet.start()
    sent: dict[str, int] = {}
    try:
        with FleetClient(SessionSettings(connect=(plan.endpoint,)), cfg.fleet,
                         timeout=10.0) as cli:
            wait_fleet_ready(fleet, status_probe(cli), 2, lambda m: None, "test")
            k = FleetKeys(cfg.fleet)
            keys = [k.robot_plan("r1"), k.robot_state("r1"), k.robot_events("r1"),
                    k.robot_plan("r2"), k.fleet_status(), k.map(), k.order_status("x"),
                    f"{k.prefix}/junk/key"]
            with open_session(SessionSettings(connect=(plan.endpoint,))) as s:
                for what, payload in hostile_payloads().items():
                    for key in keys:
                        s.put(key, payload)
                    sent[what] = len(keys)
                    for q in (k.orders_submit(), k.orders_cancel(), k.order_status("x")):
                        list(s.get(q, payload=payload, timeout=5.0))
                for i in range(2000):
                    s.put(k.order_status(f"junk{i}"), b'{"order_id": 1}')
                sent["junk status keys"] = 2000
                for _ in range(20):  # a second of spoofing, at the agents' state rate
                    s.put(k.robot_state("r2"), _spoofed_state(time.time() - fleet.plan.epoch))
                    time.sleep(0.05)
                sent["spoofed robot_id"] = 20
            time.sleep(1.0)
            assert fleet.died() == [], [c.name for c in fleet.died()]
            stations = sorted(st.name for st in cli.fleet_map().stations
                              if not st.name.startswith("dock"))
            after = Order(order_id="after", tasks=[TaskSpec(
                task_id="t", station=stations[0], window=TimeWindow(earliest=0, latest=600),
                service_time=1.0)])
            final = cli.submit_and_wait(after, timeout=120.0)
            assert final.state == "completed", final
        codes = fleet.stop()
    finally:
        fleet.stop()
    assert all(c == 0 for c in codes.values()), codes
    with open(mcap, "rb") as f:
        n = sum(1 for _ in make_reader(f).iter_messages())
    print(f"survived: {sent}; the plain mcap reader read {n} messages")
    assert n > sum(sent.values())
