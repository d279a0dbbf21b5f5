"""VDA 5050 end to end: router, dispatcher, mosquitto, the bridge and two VDA-mode agents.

Orders go in through FleetClient and come out as MQTT orders; the agents speak only
MQTT. Every MQTT message of the run (a test client on `uagv/#`) is checked against
the official schemas when `../shared/vda5050/2.1.0/` is there.
"""

from __future__ import annotations

import json
import signal
import subprocess
import threading
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from dispatcher.client import FleetClient, NoDispatcher
from fleetbus import open_session
from schemas.transport import SessionSettings
from tests.procs import (
    endpoint,
    free_port,
    spawn,
    stop,
    wait_for,
    wait_live_robots,
    wait_port,
    write_fast_fleet,
)
from tests.reliability.harness import FLEET, KEYS, Watch, order
from tests.vda5050.conftest import SCHEMA_DIR, TOPICS
from tests.vda5050_bridge.conftest import Broker, broker  # noqa: F401 - fixture

pytestmark = pytest.mark.e2e
SPEED = 10.0
ROBOTS = ("r1", "r2")


@dataclass
class Sniffer:
    """Every message on `uagv/#`, with the monotonic time it arrived."""

    seen: list[tuple[float, str, bytes]] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def on_message(self, client: Any, userdata: Any, msg: Any) -> None:
        with self.lock:
            self.seen.append((time.monotonic(), msg.topic, bytes(msg.payload)))

    def of(self, serial: str, which: str) -> list[tuple[float, dict[str, Any]]]:
        with self.lock:
            items = list(self.seen)
        return [(t, json.loads(p)) for t, name, p in items
                if name.split("/")[3:] == [serial, which]]


@dataclass
class VdaFleet:
    tmp: Path
    ep: str
    epoch: float
    client: FleetClient
    watch: Watch
    sniffer: Sniffer
    agents: dict[str, subprocess.Popen[bytes]]
    session: Any
    broker: Broker

    def logs(self) -> str:
        return "\n".join(f"--- {p.name}\n" + p.read_text(errors="replace")[-3000:]
                         for p in sorted(self.tmp.glob("*.log")))


@pytest.fixture
def vda_fleet(tmp_path: Path, broker: Broker) -> Iterator[VdaFleet]:  # noqa: F811
    import paho.mqtt.client as mqtt

    port = free_port()
    ep = endpoint(port)
    cfg = write_fast_fleet(tmp_path, FLEET, len(ROBOTS), SPEED)
    epoch = time.time()
    clock = ["--epoch", repr(epoch), "--speed", repr(SPEED)]
    procs: list[subprocess.Popen[bytes]] = []
    sniffer = Sniffer()
    sniff = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id="test-sniffer")
    sniff.on_message = sniffer.on_message
    sniff.on_connect = lambda c, *_: c.subscribe("uagv/#", qos=1)
    sniff.connect("127.0.0.1", broker.port)
    sniff.loop_start()
    agents: dict[str, subprocess.Popen[bytes]] = {}
    f: VdaFleet | None = None
    try:
        procs.append(spawn(["router", "--listen", ep], tmp_path / "router.log"))
        wait_port(port)
        with open_session(SessionSettings(connect=(ep,))) as session:
            watch = Watch()
            subs = watch.attach(session)
            client = FleetClient(SessionSettings(connect=(ep,)), fleet=FLEET, timeout=20.0)
            f = VdaFleet(tmp_path, ep, epoch, client, watch, sniffer, agents, session,
                         broker)
            try:
                procs.append(spawn(["dispatcher", "--config", str(cfg), "--connect", ep,
                                    "--journal", str(tmp_path / "journal.db"), *clock],
                                   tmp_path / "dispatcher.log"))
                procs.append(spawn(["vda5050-bridge", "--broker", broker.url, "--config",
                                    str(cfg), "--connect", ep, *clock],
                                   tmp_path / "bridge.log"))
                for rid in ROBOTS:
                    agents[rid] = spawn(["agent", "--vda5050", broker.url, "--id", rid,
                                         "--config", str(cfg), *clock],
                                        tmp_path / f"agent-{rid}.log")

                def all_alive() -> bool:
                    try:
                        fs = client.fleet_status(timeout=3.0)
                    except NoDispatcher:
                        return False
                    return {r.robot_id for r in fs.robots if r.alive} >= set(ROBOTS)

                wait_for(all_alive, 60.0, "the dispatcher to see r1 and r2 alive", period=0.2)
                yield f
            except BaseException:
                print(f.logs())
                for rid in ROBOTS:
                    last = sniffer.of(rid, "state")[-1:]
                    print(f"last state of {rid}:", json.dumps(last[0][1]) if last else None)
                raise
            finally:
                for p in [*agents.values(), *procs[1:]]:
                    code = stop(p)
                    assert code in (0, -signal.SIGKILL), (p.args, code)
                client.close()
                for s in subs:
                    s.undeclare()
    finally:
        for p in procs:
            stop(p)
        sniff.loop_stop()
        sniff.disconnect()


def _validate_all(sniffer: Sniffer) -> int:
    """Every sniffed message against its official schema; the count checked."""
    jsonschema = pytest.importorskip("jsonschema")
    validators = {}
    for name in TOPICS:
        schema = json.loads((SCHEMA_DIR / f"{name}.schema").read_text())
        cls = jsonschema.validators.validator_for(schema)
        validators[name] = cls(schema, format_checker=cls.FORMAT_CHECKER)
    bad = []
    with sniffer.lock:
        items = list(sniffer.seen)
    for _, name, payload in items:
        which = name.split("/")[-1]
        errors = list(validators[which].iter_errors(json.loads(payload)))
        bad += [f"{name}: {'/'.join(map(str, e.path))}: {e.message}" for e in errors]
    assert not bad, "\n".join(bad[:20])
    return len(items)


def test_orders_complete_through_the_bridge_once_each(vda_fleet: VdaFleet) -> None:
    """An order of 3 tasks completes over MQTT; a cancel arrives as cancelOrder; after a
    broker restart (tokens dropped, robots back) another order completes, every task
    FINISHED exactly once; a VDA agent killed with SIGKILL goes CONNECTIONBROKEN (its
    last will) and its token drops; every MQTT message of the run is schema-valid."""
    f = vda_fleet
    t0 = time.monotonic()
    stations = sorted(s.name for s in f.client.fleet_map().stations)
    picked = [stations[0], stations[len(stations) // 2], stations[-1]]
    final = f.client.submit_and_wait(order("vda-1", *picked, service=2.0), timeout=90.0)
    assert final.state == "completed", final
    served = time.monotonic() - t0

    finished: Counter[str] = Counter()
    for rid in ROBOTS:
        seen_by_agent: set[str] = set()
        for _, st in f.sniffer.of(rid, "state"):
            for a in st["actionStates"]:
                if a["actionStatus"] == "FINISHED" and a.get("actionType") == "pick":
                    seen_by_agent.add(a["actionId"])
        finished.update(seen_by_agent)
        log = (f.tmp / f"agent-{rid}.log").read_text()
        for aid in seen_by_agent:
            assert log.count(f"action {aid} (pick) FINISHED") == 1, aid
    assert finished == Counter({f"vda-1:vda-1-{k}": 1 for k in range(3)}), finished

    # A cancel reaches the AGV: as cancelOrder when the task's node is on the released
    # base (6.6.3), else as an update whose horizon no longer holds its pick (6.6.2).
    f.client.submit(order("vda-2", stations[1], service=300.0))
    wait_for(lambda: (st := f.watch.last("vda-2")) is not None
             and st.tasks[0].robot_id is not None, 30.0, "vda-2 to be assigned")
    robot = str(f.watch.last("vda-2").tasks[0].robot_id)  # type: ignore[union-attr]
    t_cancel = time.monotonic()
    f.client.cancel("vda-2")

    def pending(st: dict[str, Any]) -> bool:
        return any(a["actionId"] == "vda-2:vda-2-0" and a["actionStatus"] in (
            "WAITING", "INITIALIZING", "RUNNING") for a in st["actionStates"])

    def cancel_reached() -> bool:
        if any(t >= t_cancel and any(a["actionType"] == "cancelOrder" for a in m["actions"])
               for t, m in f.sniffer.of(robot, "instantActions")):
            return True
        states = f.sniffer.of(robot, "state")
        return any(pending(m) for _, m in states) and bool(states) and not pending(
            states[-1][1]) and states[-1][0] >= t_cancel

    wait_for(cancel_reached, 30.0, f"the cancel to reach {robot}")
    wait_for(lambda: (st := f.watch.last("vda-2")) is not None and st.state == "cancelled",
             30.0, "vda-2 cancelled")

    # The broker restarts: the bridge drops every token while it is away (the dispatcher
    # sees the robots lost), the agents come back ONLINE, and an order after it is served
    # once, nothing before it twice.
    t_down = time.monotonic()
    f.broker.stop()
    wait_for(lambda: all(f.watch.drop_time(r, after=t_down) is not None for r in ROBOTS),
             20.0, "both tokens to drop with the broker")
    f.broker.start()
    wait_for(lambda: f.watch.live() >= set(ROBOTS), 30.0, "both robots back after the broker")
    final = f.client.submit_and_wait(order("vda-3", stations[2], stations[-2], service=2.0),
                                     timeout=90.0)
    assert final.state == "completed", final
    ends: Counter[str] = Counter()
    for rid in ROBOTS:
        log = (f.tmp / f"agent-{rid}.log").read_text()
        ends.update(line.split(" action ")[1].split(" ")[0] for line in log.splitlines()
                    if " action " in line and line.endswith("(pick) FINISHED"))
    # every task of vda-1 and vda-3 FINISHED once over both robots, vda-2 (cancelled) never
    assert ends == Counter({**{f"vda-1:vda-1-{k}": 1 for k in range(3)},
                            **{f"vda-3:vda-3-{k}": 1 for k in range(2)}}), ends

    # SIGKILL: no OFFLINE, the broker publishes the last will; the bridge drops the token.
    t_kill = time.monotonic()
    f.agents["r2"].send_signal(signal.SIGKILL)
    f.agents["r2"].wait(10)
    wait_for(lambda: any(m["connectionState"] == "CONNECTIONBROKEN" and t >= t_kill
                         for t, m in f.sniffer.of("r2", "connection")), 30.0,
             "r2's last will CONNECTIONBROKEN")
    wait_for(lambda: f.watch.drop_time("r2", after=t_kill) is not None, 15.0,
             "r2's liveliness token to drop")

    def tokens() -> set[str]:
        return {str(r.ok.key_expr).split("/")[-2]
                for r in f.session.liveliness().get(KEYS.robot_alive("*"), timeout=2.0)
                if r.ok is not None}

    # A query, not only the subscriber: r1's token stays, r2's is gone (polled: under load
    # a first query can come back empty before the router answers for the bridge).
    wait_for(lambda: tokens() == {"r1"}, 20.0, "a liveliness query to find r1 only",
             period=0.5)
    assert "r2" not in f.watch.live() and "r1" in f.watch.live()

    if SCHEMA_DIR.is_dir():
        n = _validate_all(f.sniffer)
        assert n > 10
    print(f"vda5050 e2e: order served in {served:.1f} s wall, "
          f"{len(f.sniffer.seen)} MQTT messages, kill to token drop "
          f"{(f.watch.drop_time('r2', after=t_kill) or 0) - t_kill:.1f} s")


def test_up_vda5050_runs_the_fleet_through_a_broker_it_starts(tmp_path: Path) -> None:
    """`up --vda5050` starts mosquitto, the bridge and VDA agents; an order completes and
    Ctrl-C stops everything cleanly."""
    from schemas.orders import Order, TaskSpec, TimeWindow
    from tests.vda5050_bridge.conftest import MOSQUITTO

    if MOSQUITTO is None:
        pytest.skip("no mosquitto (Debian's MQTT broker): `make broker` installs it as root")
    port = free_port()
    ep = endpoint(port)
    run = tmp_path / "run"
    up = spawn(["up", "--robots", "2", "--speed", "20", "--listen", ep, "--vda5050",
                "--run-dir", str(run), "--quiet"], tmp_path / "up.log")
    try:
        wait_port(port, 60.0)
        with FleetClient(SessionSettings(connect=(ep,)), timeout=10.0) as client:
            wait_live_robots(client, 2, 90.0, "2 live VDA robots behind the bridge")
            station = sorted(s.name for s in client.fleet_map().stations)[0]
            final = client.submit_and_wait(Order(order_id="up-vda", tasks=[
                TaskSpec(task_id="a", station=station, window=TimeWindow(earliest=0, latest=400),
                         service_time=1.0)]), timeout=60.0)
            assert final.state == "completed", final
        up.send_signal(signal.SIGINT)
        assert up.wait(60) == 0, (tmp_path / "up.log").read_text()
    finally:
        if up.poll() is None:
            stop(up)
    assert "FINISHED" in (run / "agent-r1.log").read_text() + (run / "agent-r2.log").read_text()
    assert "OFFLINE: token dropped" in (run / "bridge.log").read_text()
