"""`antfleet vda5050-bridge`: the shell around one `RobotLink` per robot.

A Zenoh client of the fleet and an MQTT client of the broker. Zenoh and paho
callbacks only enqueue; one loop drains both, calls the links and does the I/O:
plans (advanced subscriber with history, as the agents') become `order` and
`instantActions`; `state` becomes `robots/<id>/state` (and task events); `connection`
and `factsheet` decide the robot's liveliness token (ONLINE and a factsheet that fits
the config). Identity always comes from the topic or key. While the
broker is away every token is dropped (nothing is known of the AGVs then); the
retained `connection` messages re-declare them once it is back.
"""

from __future__ import annotations

import queue
import sys
import threading
import time
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from typing import Any

from fleetbus import open_session
from schemas.common import MAX_TEXT
from schemas.config import FleetConfig
from schemas.errors import SchemaError
from schemas.fleet import FleetClock, FleetStatus
from schemas.keys import FleetKeys, parse_key
from schemas.robot import PauseReply, PauseRequest
from schemas.transport import SessionSettings
from vda5050.errors import TopicError
from vda5050.instant_map import START_PAUSE, STOP_PAUSE
from vda5050.order_map import OrderSettings
from vda5050.topics import Topic, parse_topic, topic
from vda5050_bridge.errors import RouterUnreachable
from vda5050_bridge.link import Outgoing, Reading, RobotLink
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


@dataclass
class _Shell:
    """The bridge's I/O around its links: MQTT out, Zenoh state/events/tokens out."""

    mqtt: MqttLink
    session: Any
    keys: FleetKeys
    links: dict[tuple[str, str], RobotLink]
    state_pubs: dict[str, Any] = field(default_factory=dict)
    event_pubs: dict[str, Any] = field(default_factory=dict)
    tokens: dict[str, Any] = field(default_factory=dict)

    def send(self, link: RobotLink, out: list[Outgoing]) -> None:
        for o in out:
            self.mqtt.publish(topic(link.manufacturer, link.serial_number, o.topic),
                              o.message.to_bytes())
            what = getattr(o.message, "orderId", None)
            upd = getattr(o.message, "orderUpdateId", None)
            acts = getattr(o.message, "actions", None) if o.topic is Topic.INSTANT_ACTIONS else None
            _log(f"bridge {link.robot_id}: sent {o.topic.value}"
                 + (f" {what}/{upd}" if what is not None else "")
                 + (" " + ", ".join(a.actionType for a in acts) if acts else ""))

    def sync_token(self, link: RobotLink, why: str) -> bool:
        """The robot's liveliness token present exactly while the link is live; True (and
        a log line) when it changed."""
        rid = link.robot_id
        if link.live and rid not in self.tokens:
            self.tokens[rid] = self.session.liveliness().declare_token(self.keys.robot_alive(rid))
            _log(f"bridge {rid}: {why}: token declared")
            return True
        if not link.live and rid in self.tokens:
            self.tokens.pop(rid).undeclare()
            _log(f"bridge {rid}: {why}: token dropped")
            return True
        return False

    def broker_lost(self) -> None:
        if self.tokens:
            _log("antfleet vda5050-bridge: broker lost; every robot's token dropped")
        for link in self.links.values():
            link.alive = False
            self.sync_token(link, "broker lost")

    def on_mqtt(self, name: str, payload: bytes, now: float, wall: datetime) -> None:
        try:
            t = parse_topic(name)
        except TopicError as exc:
            _log(f"antfleet vda5050-bridge: {exc}")
            return
        link = self.links.get((t.manufacturer, t.serial_number))
        if link is None:
            return
        if t.topic is Topic.STATE:
            self._state(link, link.on_state(payload, now, wall))
            return
        if t.topic is Topic.CONNECTION:
            out, line = link.on_connection(payload, wall)
        elif t.topic is Topic.FACTSHEET:
            out, line = link.on_factsheet(payload, wall)
        else:
            return
        if not self.sync_token(link, line):
            _log(f"bridge {link.robot_id}: {line}")
        self.send(link, out)

    def _state(self, link: RobotLink, reading: Reading) -> None:
        self.send(link, reading.send)
        for line in reading.log:
            _log(f"bridge {link.robot_id}: {line}")
        for ev in reading.events:
            self.event_pubs[link.robot_id].put(ev.to_bytes())
            _log(f"bridge {link.robot_id}: {ev.kind.value} task={ev.task_id}"
                 + (f" reason={ev.reason}" if ev.reason else ""))
        if reading.state is not None:
            self.state_pubs[link.robot_id].put(reading.state.to_bytes())

    def on_plan(self, link: RobotLink, payload: bytes, now: float, wall: datetime) -> None:
        out, events, lines = link.on_plan(payload, now, wall)
        for ev in events:
            self.event_pubs[link.robot_id].put(ev.to_bytes())
        for line in lines:
            _log(f"bridge {link.robot_id}: {line}")
        self.send(link, out)

    def on_pause(self, link: RobotLink, query: Any, now: float, wall: datetime) -> None:
        """An operator's `robots/<id>/pause` query: startPause/stopPause to the AGV, then
        the reply (an error naming the problem for a bad payload or an AGV away)."""
        raw = query.payload
        try:
            try:
                req = PauseRequest.from_bytes(raw.to_bytes() if raw is not None else b"")
            except SchemaError as exc:
                query.reply_err(f"robot {link.robot_id!r}: bad pause request: "
                                f"{exc}"[:MAX_TEXT].encode())
                return
            out, why = link.pause(req.paused, wall)
            if why is not None:
                query.reply_err(why[:MAX_TEXT].encode())
                return
            self.send(link, out)
            reply = PauseReply(robot_id=link.robot_id, stamp=max(now, 0.0), paused=req.paused,
                               note=f"{START_PAUSE if req.paused else STOP_PAUSE} sent; "
                               "the AGV's state reports paused")
            query.reply(query.key_expr, reply.to_bytes())
        except Exception as exc:  # noqa: BLE001 - zenoh.ZError (the querier gone): not fatal
            _log(f"bridge {link.robot_id}: could not answer a pause query: {str(exc)[:200]}")
        finally:
            query.drop()

    def close(self) -> None:
        for tok in self.tokens.values():
            tok.undeclare()
        self.tokens.clear()


def _open_session(opts: BridgeOptions) -> Any:
    settings = replace(opts.settings, connect_timeout_s=opts.connect_timeout_s)
    try:
        return open_session(settings)
    except Exception as exc:  # noqa: BLE001 - zenoh.ZError is not importable without zenoh
        where = ", ".join(settings.connect) or f"the endpoints of {settings.config_file}"
        raise RouterUnreachable(f"no Zenoh router at {where} (gave up after "
                                f"{opts.connect_timeout_s:g} s): {str(exc)[:200]}") from None


def run_bridge(opts: BridgeOptions, stop: threading.Event) -> int:
    """Bridge every robot of the config until `stop` is set; raises `BridgeError` at start."""
    cfg = opts.config
    links = {r.vda_identity(): RobotLink(r, order_settings(cfg), opts.lookahead_s)
             for r in cfg.robots}
    session = _open_session(opts)
    subs = [topic(m, s, t) for (m, s) in links for t in
            (Topic.STATE, Topic.CONNECTION, Topic.FACTSHEET)]
    shell = _Shell(MqttLink(opts.broker, f"antfleet-bridge-{cfg.fleet}", subs), session,
                   FleetKeys(cfg.fleet), links)
    entities: list[Any] = []
    try:
        shell.mqtt.start(opts.connect_timeout_s)
        zin = _declare(shell, opts, entities)
        clock = _clock(opts, zin, stop)
        if clock is None:
            return 0
        _log(f"antfleet vda5050-bridge: fleet {cfg.fleet!r}, {len(links)} robots, broker "
             f"{opts.broker}, speed x{clock.speed:g}")
        _loop(shell, zin, clock, stop)
    finally:
        shell.close()
        for ent in reversed(entities):
            undeclare = getattr(ent, "undeclare", None)
            if undeclare is not None:
                undeclare()
        shell.mqtt.stop()
        session.close()
    _log(f"antfleet vda5050-bridge: stopped ({shell.mqtt.dropped} MQTT messages dropped: "
         "over 1 MiB or the inbox full)")
    return 0


Inbox = queue.SimpleQueue[tuple[str, str, Any]]  # (kind, robot id, payload or zenoh.Query)


def _declare(shell: _Shell, opts: BridgeOptions, entities: list[Any]) -> Inbox:
    """Plan subscribers (and fleet/status without --epoch) feeding one inbox; the robots'
    state and event publishers."""
    import zenoh
    import zenoh.ext

    keys, session = shell.keys, shell.session
    by_robot = {ln.robot_id for ln in shell.links.values()}
    zin: Inbox = queue.SimpleQueue()

    def on_plan(sample: zenoh.Sample) -> None:
        parsed = parse_key(str(sample.key_expr))
        if parsed is not None and parsed.entity in by_robot:
            zin.put(("plan", parsed.entity, sample.payload.to_bytes()))

    def on_status(sample: zenoh.Sample) -> None:
        zin.put(("status", "", sample.payload.to_bytes()))

    for rid in sorted(by_robot):
        entities.append(zenoh.ext.declare_advanced_subscriber(
            session, keys.robot_plan(rid), on_plan,
            history=zenoh.ext.HistoryConfig(detect_late_publishers=True),
            recovery=zenoh.ext.RecoveryConfig(periodic_queries=None, heartbeat=True)))
    if opts.epoch is None:
        entities.append(session.declare_subscriber(keys.fleet_status(), on_status))
    for rid in sorted(by_robot):
        # Answered from the loop (the query object is kept): the link decides, then replies.
        entities.append(session.declare_queryable(
            keys.robot_pause(rid), lambda q, rid=rid: zin.put(("pause", rid, q))))
    for rid in sorted(by_robot):
        shell.state_pubs[rid] = session.declare_publisher(keys.robot_state(rid))
        shell.event_pubs[rid] = session.declare_publisher(
            keys.robot_events(rid), congestion_control=zenoh.CongestionControl.BLOCK)
    entities += [*shell.state_pubs.values(), *shell.event_pubs.values()]
    return zin


def _loop(shell: _Shell, zin: Inbox, clock: FleetClock, stop: threading.Event) -> None:
    by_robot = {ln.robot_id: ln for ln in shell.links.values()}
    next_tick = time.monotonic()
    while not stop.is_set():
        now = clock.now()
        wall = datetime.now(UTC)
        if not shell.mqtt.connected and any(ln.alive for ln in shell.links.values()):
            shell.broker_lost()
        # The AGVs' states first: a plan made before a task finished must meet the
        # completion already counted, so the order for it leaves the task out.
        while True:
            try:
                name, payload = shell.mqtt.inbox.get_nowait()
            except queue.Empty:
                break
            shell.on_mqtt(name, payload, now, wall)
        while True:
            try:
                kind, rid, payload = zin.get_nowait()
            except queue.Empty:
                break
            if kind == "plan":
                shell.on_plan(by_robot[rid], payload, now, wall)
            elif kind == "pause":
                shell.on_pause(by_robot[rid], payload, now, wall)
        if time.monotonic() >= next_tick:
            next_tick = time.monotonic() + TICK_S
            for link in shell.links.values():
                shell.send(link, link.tick(now, wall))
        stop.wait(LOOP_S)


def _clock(opts: BridgeOptions, inbox: Inbox,
           stop: threading.Event) -> FleetClock | None:
    """--epoch/--speed, else the first fleet/status; plans seen meanwhile are kept."""
    if opts.epoch is not None:
        return FleetClock(epoch=opts.epoch, speed=opts.speed or opts.config.speed)
    _log("antfleet vda5050-bridge: no --epoch, waiting for fleet/status")
    held: list[tuple[str, str, Any]] = []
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
