"""`antfleet agent --vda5050 mqtt://...`: one simulated AGV that speaks only MQTT.

It registers `connection` CONNECTIONBROKEN (retained) as its last will, publishes
its `factsheet` and then ONLINE (both retained) on every connect, takes `order` and
`instantActions` from its own topics, and sends `state` every second (wall) and at
once when something changed (a node reached, an action's status). A stop signal
publishes OFFLINE (retained) and disconnects in order.
"""

from __future__ import annotations

import queue
import sys
import threading
import time
from dataclasses import dataclass
from datetime import UTC, datetime

from schemas.config import FleetConfig
from schemas.fleet import FleetClock
from schemas.robot import Pose2D
from vda5050.connection_map import connection
from vda5050.errors import TopicError, VdaDecodeError
from vda5050.messages.connection import ConnectionState
from vda5050.messages.instant_actions import InstantActions
from vda5050.messages.order import Order
from vda5050.messages.state import ActionStatus
from vda5050.parse import parse
from vda5050.topics import HeaderStamper, Topic, parse_topic, topic
from vda5050_bridge.agv import SimAgv
from vda5050_bridge.mqtt import BrokerUrl, MqttLink, Will

STATE_PERIOD_S = 1.0  # wall; 6.10.6 asks for at most 30 s, events send at once
LOOP_S = 0.02


@dataclass(frozen=True)
class VdaAgentOptions:
    robot_id: str
    config: FleetConfig
    broker: BrokerUrl
    start: Pose2D
    epoch: float | None = None
    speed: float | None = None
    connect_timeout_s: float = 10.0


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run_vda_agent(opts: VdaAgentOptions, stop: threading.Event) -> int:
    """Run the AGV until `stop` is set; raises `BrokerUnreachable` at start."""
    rid = opts.robot_id
    robot = opts.config.robot(rid)
    manufacturer, serial = robot.vda_identity()
    clock = FleetClock(epoch=opts.epoch if opts.epoch is not None else time.time(),
                       speed=opts.speed or opts.config.speed)
    conn_stamper = HeaderStamper(manufacturer, serial)
    conn_topic = topic(manufacturer, serial, Topic.CONNECTION)

    def conn(state: ConnectionState) -> bytes:
        return connection(conn_stamper.stamp(Topic.CONNECTION, datetime.now(UTC)),
                          state).to_bytes()

    online = threading.Event()
    mqtt = MqttLink(opts.broker, f"antfleet-agv-{manufacturer}-{serial}",
                    [topic(manufacturer, serial, Topic.ORDER),
                     topic(manufacturer, serial, Topic.INSTANT_ACTIONS)],
                    will=Will(conn_topic, conn(ConnectionState.CONNECTIONBROKEN)),
                    on_connect=online.set)
    agv = SimAgv(robot, opts.config.fleet, opts.start.x, opts.start.y, opts.start.theta,
                 clock.now(), manufacturer, serial)
    state_topic = topic(manufacturer, serial, Topic.STATE)
    factsheet_topic = topic(manufacturer, serial, Topic.FACTSHEET)
    mqtt.start(opts.connect_timeout_s)
    _log(f"antfleet agent {rid}: VDA 5050 AGV {manufacturer}/{serial} on {opts.broker} at "
         f"({opts.start.x:g}, {opts.start.y:g}), speed x{clock.speed:g}")
    reported: dict[str, ActionStatus] = {}
    try:
        last_state = 0.0
        while not stop.is_set():
            if online.is_set():
                online.clear()
                # The factsheet before ONLINE, so a master control knows the AGV when it
                # appears; on every connect, since a broker restarted without persistence
                # lost the retained one. Retained, as 6.15 asks.
                mqtt.publish(factsheet_topic, agv.factsheet(datetime.now(UTC)).to_bytes(),
                             retain=True)
                mqtt.publish(conn_topic, conn(ConnectionState.ONLINE), retain=True)
                last_state = 0.0
            now = clock.now()
            changed = agv.tick(now)
            while True:
                try:
                    name, payload = mqtt.inbox.get_nowait()
                except queue.Empty:
                    break
                changed |= _handle(agv, rid, name, payload, now)
            changed |= agv.tick(now)
            if agv.want_factsheet:
                agv.want_factsheet = False
                mqtt.publish(factsheet_topic, agv.factsheet(datetime.now(UTC)).to_bytes(),
                             retain=True)
            for aid, st in agv.actions.items():
                if reported.get(aid) is not st.actionStatus:
                    reported[aid] = st.actionStatus
                    _log(f"agent {rid}: t={now:.2f} action {aid} ({st.actionType}) "
                         f"{st.actionStatus.value}")
            if changed or time.monotonic() - last_state >= STATE_PERIOD_S:
                mqtt.publish(state_topic, agv.state(now, datetime.now(UTC)).to_bytes())
                last_state = time.monotonic()
            stop.wait(LOOP_S)
        if mqtt.connected:
            mqtt.publish_wait(conn_topic, conn(ConnectionState.OFFLINE), retain=True)
    finally:
        mqtt.stop()
    _log(f"antfleet agent {rid}: stopped")
    return 0


def _handle(agv: SimAgv, rid: str, name: str, payload: bytes, now: float) -> bool:
    try:
        which = parse_topic(name).topic
        if which is Topic.ORDER:
            order = parse(Order, payload)
            took = agv.on_order(order)
            _log(f"agent {rid}: t={now:.2f} order {order.orderId}/{order.orderUpdateId} "
                 f"{'taken' if took else 'refused'}")
            return True
        if which is Topic.INSTANT_ACTIONS:
            msg = parse(InstantActions, payload)
            agv.on_instant(msg, now)
            _log(f"agent {rid}: t={now:.2f} instantActions "
                 + ", ".join(a.actionType for a in msg.actions))
            return True
    except (TopicError, VdaDecodeError) as exc:
        _log(f"agent {rid}: ignored a message on {name[:200]}: {str(exc)[:300]}")
    return False


__all__ = ["VdaAgentOptions", "run_vda_agent"]
