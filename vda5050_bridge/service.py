"""`antfleet vda5050-bridge`: the shell around one `RobotLink` per robot.

A Zenoh client of the fleet and an MQTT client of the broker. Zenoh and paho
callbacks only enqueue; one loop drains both, calls the links and does the I/O:
plans (advanced subscriber with history, as the agents') become `order` and
`instantActions`; `state` becomes `robots/<id>/state` (and task events), `connection`
the robot's liveliness token. Identity always comes from the topic or key. While the
broker is away every token is dropped (nothing is known of the AGVs then); the
retained `connection` messages re-declare them once it is back.
"""

from __future__ import annotations

import queue
import sys
import threading
import time
from dataclasses import dataclass, replace
from datetime import UTC, datetime
from typing import Any

from fleetbus import open_session
from schemas.config import FleetConfig
from schemas.errors import SchemaError
from schemas.fleet import FleetClock, FleetStatus
from schemas.keys import FleetKeys, parse_key
from schemas.transport import SessionSettings
from vda5050.errors import TopicError, VdaDecodeError
from vda5050.factsheet_check import check_factsheet
from vda5050.messages.factsheet import Factsheet
from vda5050.order_map import OrderSettings
from vda5050.parse import parse
from vda5050.topics import Topic, parse_topic, topic
from vda5050_bridge.errors import RouterUnreachable
from vda5050_bridge.link import Outgoing, RobotLink
from vda5050_bridge.mqtt import BrokerUrl, MqttLink

LOOP_S = 0.02  # wall s between inbox drains
TICK_S = 0.1  # wall s between base extensions
LOOKAHEAD_S = 2.0  # fleet s: the base grows this long before the robot must wait
SERVICE_TIME_KEY = "duration"  # our VDA agent's pick/drop parameter: the task's service time


@dataclass(frozen=True)
class BridgeOptions:
    config: FleetConfig
    settings: SessionSettings
    broker: BrokerUrl
    connect_timeout_s: float = 10.0
    epoch: float | None = None
    speed: float | None = None
    lookahead_s: float = LOOKAHEAD_S


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def order_settings(config: FleetConfig) -> OrderSettings:
    return OrderSettings(map_id=config.fleet, service_time_key=SERVICE_TIME_KEY,
                         start_deviation_xy=config.agent.plan_start_tolerance_m)


def run_bridge(opts: BridgeOptions, stop: threading.Event) -> int:
    """Bridge every robot of the config until `stop` is set; raises `BridgeError` at start."""
    import zenoh
    import zenoh.ext

    cfg = opts.config
    keys = FleetKeys(cfg.fleet)
    links: dict[tuple[str, str], RobotLink] = {}
    for r in cfg.robots:
        m, s = r.vda_identity()
        links[(m, s)] = RobotLink(r.robot_id, m, s, order_settings(cfg), opts.lookahead_s)
    by_robot = {ln.robot_id: ln for ln in links.values()}
    zin: queue.SimpleQueue[tuple[str, str, bytes]] = queue.SimpleQueue()

    settings = replace(opts.settings, connect_timeout_s=opts.connect_timeout_s)
    try:
        session = open_session(settings)
    except Exception as exc:  # noqa: BLE001 - zenoh.ZError is not importable without zenoh
        where = ", ".join(settings.connect) or f"the endpoints of {settings.config_file}"
        raise RouterUnreachable(f"no Zenoh router at {where} (gave up after "
                                f"{opts.connect_timeout_s:g} s): {str(exc)[:200]}") from None
    subs = [topic(m, s, t) for (m, s) in links for t in
            (Topic.STATE, Topic.CONNECTION, Topic.FACTSHEET)]
    mqtt = MqttLink(opts.broker, f"antfleet-bridge-{cfg.fleet}", subs)
    entities: list[Any] = []
    tokens: dict[str, Any] = {}
    try:
        mqtt.start(opts.connect_timeout_s)

        def on_plan(sample: zenoh.Sample) -> None:
            parsed = parse_key(str(sample.key_expr))
            if parsed is not None and parsed.entity in by_robot:
                zin.put(("plan", parsed.entity, sample.payload.to_bytes()))

        def on_status(sample: zenoh.Sample) -> None:
            zin.put(("status", "", sample.payload.to_bytes()))

        for rid in by_robot:
            entities.append(zenoh.ext.declare_advanced_subscriber(
                session, keys.robot_plan(rid), on_plan,
                history=zenoh.ext.HistoryConfig(detect_late_publishers=True),
                recovery=zenoh.ext.RecoveryConfig(periodic_queries=None, heartbeat=True)))
        if opts.epoch is None:
            entities.append(session.declare_subscriber(keys.fleet_status(), on_status))
        state_pubs = {rid: session.declare_publisher(keys.robot_state(rid)) for rid in by_robot}
        event_pubs = {rid: session.declare_publisher(
            keys.robot_events(rid), congestion_control=zenoh.CongestionControl.BLOCK)
            for rid in by_robot}
        entities += [*state_pubs.values(), *event_pubs.values()]

        clock = _clock(opts, zin, stop)
        if clock is None:
            return 0
        _log(f"antfleet vda5050-bridge: fleet {cfg.fleet!r}, {len(links)} robots, broker "
             f"{opts.broker}, speed x{clock.speed:g}")

        def send(link: RobotLink, out: list[Outgoing]) -> None:
            for o in out:
                mqtt.publish(topic(link.manufacturer, link.serial_number, o.topic),
                             o.message.to_bytes())
                what = getattr(o.message, "orderId", None)
                upd = getattr(o.message, "orderUpdateId", None)
                _log(f"bridge {link.robot_id}: sent {o.topic.value}"
                     + (f" {what}/{upd}" if what is not None else ""))

        def set_alive(link: RobotLink, alive: bool) -> None:
            if alive and link.robot_id not in tokens:
                tokens[link.robot_id] = session.liveliness().declare_token(
                    keys.robot_alive(link.robot_id))
            elif not alive and link.robot_id in tokens:
                tokens.pop(link.robot_id).undeclare()

        next_tick = time.monotonic()
        while not stop.is_set():
            now = clock.now()
            wall = datetime.now(UTC)
            if not mqtt.connected and tokens:
                _log("antfleet vda5050-bridge: broker lost; every robot's token dropped")
                for link in links.values():
                    link.alive = False
                    set_alive(link, False)
            # The AGVs' states first: a plan made before a task finished must meet the
            # completion already counted, so the order for it leaves the task out.
            while True:
                try:
                    name, payload = mqtt.inbox.get_nowait()
                except queue.Empty:
                    break
                try:
                    t = parse_topic(name)
                except TopicError as exc:
                    _log(f"antfleet vda5050-bridge: {exc}")
                    continue
                found = links.get((t.manufacturer, t.serial_number))
                if found is None:
                    continue
                link = found
                if t.topic is Topic.STATE:
                    reading = link.on_state(payload, now, wall)
                    send(link, reading.send)
                    for line in reading.log:
                        _log(f"bridge {link.robot_id}: {line}")
                    for ev in reading.events:
                        event_pubs[link.robot_id].put(ev.to_bytes())
                        _log(f"bridge {link.robot_id}: {ev.kind.value} task={ev.task_id}"
                             + (f" reason={ev.reason}" if ev.reason else ""))
                    if reading.state is not None:
                        state_pubs[link.robot_id].put(reading.state.to_bytes())
                elif t.topic is Topic.CONNECTION:
                    alive, line = link.on_connection(payload)
                    if alive is not None:
                        _log(f"bridge {link.robot_id}: {line}: token "
                             f"{'declared' if alive else 'dropped'}")
                        set_alive(link, alive)
                elif t.topic is Topic.FACTSHEET:
                    _check_factsheet(cfg, link, payload)
            while True:
                try:
                    kind, rid, payload = zin.get_nowait()
                except queue.Empty:
                    break
                if kind == "plan":
                    link = by_robot[rid]
                    out, events, lines = link.on_plan(payload, now, wall)
                    for ev in events:
                        event_pubs[rid].put(ev.to_bytes())
                    for line in lines:
                        _log(f"bridge {rid}: {line}")
                    send(link, out)
            if time.monotonic() >= next_tick:
                next_tick = time.monotonic() + TICK_S
                for link in links.values():
                    send(link, link.tick(now, wall))
            stop.wait(LOOP_S)
    finally:
        for tok in tokens.values():
            tok.undeclare()
        for ent in reversed(entities):
            undeclare = getattr(ent, "undeclare", None)
            if undeclare is not None:
                undeclare()
        mqtt.stop()
        session.close()
    _log(f"antfleet vda5050-bridge: stopped ({mqtt.dropped} MQTT messages dropped: over "
         "1 MiB or the inbox full)")
    return 0


def _check_factsheet(cfg: FleetConfig, link: RobotLink, payload: bytes) -> None:
    try:
        sheet = parse(Factsheet, payload)
    except VdaDecodeError as exc:
        _log(f"bridge {link.robot_id}: bad factsheet ignored: {str(exc)[:300]}")
        return
    problems = check_factsheet(sheet, cfg.robot(link.robot_id))
    if problems:
        _log(f"bridge {link.robot_id}: factsheet does not fit the config: "
             + "; ".join(str(p) for p in problems)[:900])
    else:
        _log(f"bridge {link.robot_id}: factsheet fits the config")


def _clock(opts: BridgeOptions, inbox: queue.SimpleQueue[tuple[str, str, bytes]],
           stop: threading.Event) -> FleetClock | None:
    """--epoch/--speed, else the first fleet/status; plans seen meanwhile are kept."""
    if opts.epoch is not None:
        return FleetClock(epoch=opts.epoch, speed=opts.speed or opts.config.speed)
    _log("antfleet vda5050-bridge: no --epoch, waiting for fleet/status")
    held: list[tuple[str, str, bytes]] = []
    clock: FleetClock | None = None
    while clock is None and not stop.is_set():
        try:
            item = inbox.get(timeout=0.1)
        except queue.Empty:
            continue
        if item[0] != "status":
            held.append(item)
            continue
        try:
            clock = FleetStatus.from_bytes(item[2]).clock
        except SchemaError as exc:
            _log(f"antfleet vda5050-bridge: ignoring bad fleet/status: {exc}")
            continue
        if opts.speed is not None:
            clock = FleetClock(epoch=clock.epoch, speed=opts.speed)
    for it in held:
        inbox.put(it)
    return clock


__all__ = ["BridgeOptions", "LOOKAHEAD_S", "order_settings", "run_bridge"]
