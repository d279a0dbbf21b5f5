"""VDA 5050 end to end: router, dispatcher, an MQTT broker, the bridge and two VDA agents.

Orders go in through FleetClient and come out as MQTT orders; the agents speak only
MQTT. The broker is mosquitto, or amqtt when mosquitto is absent (the `broker`
fixture). The config has a third robot, r3, whose AGV is the test itself: its
factsheet does not fit, and the bridge must refuse it. Every MQTT message of the run
(a test client on `uagv/#`) is checked against the official schemas when
`../shared/vda5050/2.1.0/` is there.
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
from datetime import UTC, datetime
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
from tests.vda5050_bridge.conftest import (  # noqa: F401 - fixture
    AMQTT,
    MOSQUITTO,
    Broker,
    broker,
    slower,
)

pytestmark = pytest.mark.e2e
SPEED = 10.0
ROBOTS = ("r1", "r2")  # with a VDA agent each; the config's r3 is played by the test


@dataclass
class Sniffer:
    """Every message on `uagv/#`, with the monotonic time it arrived."""

    seen: list[tuple[float, str, bytes]] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def on_message(self, client: Any, userdata: Any, msg: Any) -> None:
        with self.lock:
            self.seen.append((time.monotonic(), msg.topic, bytes(msg.payload)))

    def counts(self) -> Counter[str]:
        with self.lock:
            return Counter(name.split("/")[-1] for _, name, _ in self.seen)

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
    mqtt: Any  # the sniffer's paho client: the test publishes as r3's AGV with it

    def logs(self) -> str:
        return "\n".join(f"--- {p.name}\n" + p.read_text(errors="replace")[-3000:]
                         for p in sorted(self.tmp.glob("*.log")))


@pytest.fixture
def vda_fleet(tmp_path: Path, broker: Broker) -> Iterator[VdaFleet]:  # noqa: F811
    import paho.mqtt.client as mqtt

    port = free_port()
    ep = endpoint(port)
    cfg = write_fast_fleet(tmp_path, FLEET, len(ROBOTS) + 1, SPEED)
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
                         broker, sniff)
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
    """An AGV whose factsheet is slower than the config is refused (one log line naming
    the field, never a token); an order of 3 tasks completes over MQTT; a cancel arrives
    as cancelOrder, then a new order; after a broker restart (tokens dropped, robots back)
    another order completes, every task FINISHED exactly once; a VDA agent killed with
    SIGKILL goes CONNECTIONBROKEN (its last will) and its token drops; every MQTT message
    of the run is schema-valid."""
    f = vda_fleet
    _refused_r3(f)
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
    cancels_before = len(_cancel_orders(f, after=0.0))

    _cancel_reaches_the_agv(f, stations[1])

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

    t_step = time.monotonic()
    paused_for = _pause_holds_the_agv(f, stations[0])
    pause_wall = time.monotonic() - t_step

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

    assert not [a for a in f.watch.alive if a[1] == "r3"]  # refused all along
    assert not [line for line in (f.tmp / "bridge.log").read_text().splitlines()
                if line.startswith("bridge r3:") and "token declared" in line]
    n = _validate_all(f.sniffer) if SCHEMA_DIR.is_dir() else 0
    assert n > 10 or not SCHEMA_DIR.is_dir()
    print(f"vda5050 e2e ({f.broker.kind}): vda-1 served in {served:.1f} s wall; "
          f"{n} MQTT messages validated, 0 failures ({dict(f.sniffer.counts())}); "
          f"cancelOrder while serving vda-1: {cancels_before}; paused {paused_for:.1f} "
          f"fleet s (the step {pause_wall:.1f} s wall); kill to token drop "
          f"{(f.watch.drop_time('r2', after=t_kill) or 0) - t_kill:.1f} s")


def _refused_r3(f: VdaFleet) -> None:
    """The test as r3's AGV: a retained factsheet slower than the config, then ONLINE.
    The bridge refuses it in one line naming the field (the token is checked at the end)."""
    from schemas.config import RobotConfig
    from vda5050.connection_map import connection
    from vda5050.messages.connection import ConnectionState
    from vda5050.topics import HeaderStamper, Topic, topic
    from vda5050_bridge.agv import factsheet

    stamper = HeaderStamper("antfleet", "r3")
    now = datetime.now(UTC)
    sheet = slower(factsheet(RobotConfig(robot_id="r3", start="dock3"), "antfleet", "r3",
                             stamper.stamp(Topic.FACTSHEET, now).fields()), 0.5)
    f.mqtt.publish(topic("antfleet", "r3", Topic.FACTSHEET), sheet.to_bytes(), qos=1,
                   retain=True)
    f.mqtt.publish(topic("antfleet", "r3", Topic.CONNECTION), connection(
        stamper.stamp(Topic.CONNECTION, now), ConnectionState.ONLINE).to_bytes(), qos=1,
        retain=True)
    line = ("bridge r3: refused: factsheet physicalParameters.speedMax 0.5 m/s below the "
            "fleet's 1 m/s")
    wait_for(lambda: line in (f.tmp / "bridge.log").read_text(), 20.0,
             "the bridge to refuse r3's factsheet")


def _cancel_orders(f: VdaFleet, after: float, robots: tuple[str, ...] = ROBOTS
                   ) -> list[tuple[float, str, str]]:
    """(arrival, robot, actionId) of every cancelOrder sent after `after` (monotonic)."""
    return [(t, rid, a["actionId"]) for rid in robots
            for t, m in f.sniffer.of(rid, "instantActions") if t >= after
            for a in m["actions"] if a["actionType"] == "cancelOrder"]


def _holder(f: VdaFleet, pick: str) -> str | None:
    """The robot whose AGV's last state lists `pick` not yet ended."""
    for rid in ROBOTS:
        states = f.sniffer.of(rid, "state")
        if states and any(a["actionId"] == pick and a["actionStatus"] in (
                "WAITING", "INITIALIZING", "RUNNING") for a in states[-1][1]["actionStates"]):
            return rid
    return None


def _fleet_s(st: dict[str, Any]) -> float:
    """A VDA state's timestamp in fleet seconds since the epoch's wall second (speed x)."""
    return datetime.fromisoformat(st["timestamp"].replace("Z", "+00:00")).timestamp() * SPEED


PAUSE_HOLD_S = 3.0  # fleet s the paused AGV must be seen standing


def _pause_holds_the_agv(f: VdaFleet, station: str) -> float:
    """vda-4's pick is in an AGV's order; the operator pauses that robot: a schema-valid
    startPause reaches the AGV, which reports `paused` (and the bridge `paused` on the
    bus) and stands still for PAUSE_HOLD_S fleet s; after resume (stopPause) vda-4
    completes, its pick FINISHED once. Returns the fleet s it was seen standing."""
    pick = "vda-4:vda-4-0"
    f.client.submit(order("vda-4", station, service=1.0))
    wait_for(lambda: _holder(f, pick) is not None, 30.0, "vda-4's pick in an AGV's order")
    rid = _holder(f, pick) or ""
    t_pause = time.monotonic()
    reply = f.client.pause(rid)
    assert reply.robot_id == rid and reply.paused, reply

    def starts() -> list[dict[str, Any]]:
        return [m for t, m in f.sniffer.of(rid, "instantActions") if t >= t_pause
                and [a["actionType"] for a in m["actions"]] == ["startPause"]]

    wait_for(lambda: bool(starts()), 10.0, f"startPause on {rid}'s instantActions")
    if SCHEMA_DIR.is_dir():
        jsonschema = pytest.importorskip("jsonschema")
        jsonschema.validate(starts()[0], json.loads(
            (SCHEMA_DIR / "instantActions.schema").read_text()))

    def standing() -> list[dict[str, Any]]:
        """Its states since the pause that are paused and not driving, if they all stand
        at one pose."""
        held = [m for t, m in f.sniffer.of(rid, "state") if t >= t_pause
                and m.get("paused") and not m["driving"]]
        poses = {(round(m["agvPosition"]["x"], 6), round(m["agvPosition"]["y"], 6))
                 for m in held}
        return held if len(poses) == 1 else []

    wait_for(lambda: len(held := standing()) > 1 and
             _fleet_s(held[-1]) - _fleet_s(held[0]) >= PAUSE_HOLD_S, 30.0,
             f"{rid}'s AGV paused and standing for {PAUSE_HOLD_S:g} fleet s")
    held = standing()
    assert held, f"{rid}'s AGV moved while paused"
    wait_for(lambda: f.watch.states[rid][1].paused, 10.0, f"{rid}'s bus state paused")
    t_resume = time.monotonic()
    assert not f.client.pause(rid, paused=False).paused
    wait_for(lambda: any(a["actionType"] == "stopPause"
                         for t, m in f.sniffer.of(rid, "instantActions") if t >= t_resume
                         for a in m["actions"]), 10.0, f"stopPause on {rid}'s instantActions")
    wait_for(lambda: (st := f.watch.last("vda-4")) is not None and st.state.final, 60.0,
             "vda-4 to end after the resume")
    assert (st := f.watch.last("vda-4")) is not None and st.state == "completed", st
    ends = sum((f.tmp / f"agent-{r}.log").read_text().count(f"action {pick} (pick) FINISHED")
               for r in ROBOTS)
    assert ends == 1, ends
    return _fleet_s(held[-1]) - _fleet_s(held[0])


def _cancel_reaches_the_agv(f: VdaFleet, station: str) -> None:
    """vda-2's pick is in an AGV's order (its state lists it); the client cancels vda-2:
    the AGV gets cancelOrder (6.6.3), reports it FINISHED and the pick FAILED, and then
    a new order, without the pick."""
    pick = "vda-2:vda-2-0"
    f.client.submit(order("vda-2", station, service=300.0))
    wait_for(lambda: _holder(f, pick) is not None, 30.0, "vda-2's pick in an AGV's order")
    t_held = time.monotonic()
    f.client.cancel("vda-2")

    def ended() -> tuple[str, str, float] | None:
        """(robot, cancel actionId, its arrival) of a cancelOrder after the pick was seen
        held whose AGV then reported it FINISHED and the pick FAILED (the robot holding
        it: the dispatcher may move a task between the look and the cancel)."""
        for t, rid, cid in _cancel_orders(f, t_held):
            for _, st in f.sniffer.of(rid, "state"):
                status = {a["actionId"]: a["actionStatus"] for a in st["actionStates"]}
                if status.get(cid) == "FINISHED" and status.get(pick) == "FAILED":
                    return rid, cid, t
        return None

    wait_for(lambda: ended() is not None, 30.0,
             f"cancelOrder to reach the AGV holding {pick}, FINISHED there and the pick FAILED")
    robot, _, t_sent = ended() or ("", "", 0.0)
    wait_for(lambda: any(t >= t_sent for t, _ in f.sniffer.of(robot, "order")), 30.0,
             f"a new order for {robot} after the cancel")
    later = [m for t, m in f.sniffer.of(robot, "order") if t >= t_sent]
    assert later[0]["orderUpdateId"] == 0, later[0]  # a new order, not an update
    assert not any(a["actionId"] == pick for m in later for n in m["nodes"]
                   for a in n["actions"])
    wait_for(lambda: (st := f.watch.last("vda-2")) is not None and st.state == "cancelled",
             30.0, "vda-2 cancelled")


@pytest.mark.parametrize("kind", ["mosquitto", "amqtt"])
def test_up_vda5050_runs_the_fleet_through_a_broker_it_starts(tmp_path: Path,
                                                              kind: str) -> None:
    """`up --vda5050 --vda5050-broker KIND` starts that broker (mosquitto, or amqtt as
    `antfleet mqtt-broker`), the bridge and VDA agents; an order completes and Ctrl-C
    stops everything cleanly, the broker too."""
    from schemas.orders import Order, TaskSpec, TimeWindow

    if kind == "mosquitto" and MOSQUITTO is None:
        pytest.skip("no mosquitto (Debian's MQTT broker): `make broker` installs it as root")
    if kind == "amqtt" and not AMQTT:
        pytest.skip("no amqtt (pip install amqtt)")
    port = free_port()
    ep = endpoint(port)
    run = tmp_path / "run"
    up = spawn(["up", "--robots", "2", "--speed", "20", "--listen", ep, "--vda5050",
                "--vda5050-broker", kind, "--run-dir", str(run), "--quiet"],
               tmp_path / "up.log")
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
    assert f"({kind}, started here)" in (tmp_path / "up.log").read_text()
    assert "FINISHED" in (run / "agent-r1.log").read_text() + (run / "agent-r2.log").read_text()
    assert "OFFLINE: token dropped" in (run / "bridge.log").read_text()
    if kind == "amqtt":
        log = (run / "broker.log").read_text()
        assert "antfleet mqtt-broker: amqtt" in log and log.rstrip().endswith(
            "antfleet mqtt-broker: stopped"), log
