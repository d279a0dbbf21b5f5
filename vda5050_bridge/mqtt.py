"""The MQTT seam: a broker URL, and a paho-mqtt 2.x client connected with timeouts.

paho runs its network loop in its own thread (`loop_start`) and reconnects by itself;
its callbacks only enqueue, as Zenoh's do, so no blocking work runs inside them.
Subscriptions are made again in `on_connect`, since a clean session loses them when
the broker restarts.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from urllib.parse import urlsplit

import paho.mqtt.client as mqtt

from vda5050_bridge.errors import BadBrokerUrl, BrokerUnreachable

DEFAULT_PORT = 1883
CONNECT_TIMEOUT_S = 10.0
PUBLISH_TIMEOUT_S = 5.0
KEEPALIVE_S = 5  # the broker sends the last will after 1.5 x this without a packet
# Messages waiting for the loop at most: a flood from the broker is dropped (and counted),
# not queued without bound. paho itself bounds nothing it receives.
MAX_INBOX = 10_000
MAX_MESSAGE_BYTES = 1024 * 1024 + 1  # past vda5050's payload bound: refused before the queue


@dataclass(frozen=True)
class BrokerUrl:
    host: str
    port: int

    def __str__(self) -> str:
        return f"mqtt://{self.host}:{self.port}"


def parse_broker(url: str) -> BrokerUrl:
    """`mqtt://HOST[:PORT]` (port 1883 by default); anything else is `BadBrokerUrl`."""
    try:
        parts = urlsplit(url)
        port = parts.port
    except ValueError as exc:
        raise BadBrokerUrl(f"broker {url!r}: {exc}") from None
    if parts.scheme != "mqtt" or not parts.hostname or parts.path not in ("", "/"):
        raise BadBrokerUrl(f"broker {url!r} is not mqtt://HOST:PORT (only plain MQTT, "
                           "no TLS yet)")
    return BrokerUrl(parts.hostname, port or DEFAULT_PORT)


@dataclass(frozen=True)
class Will:
    topic: str
    payload: bytes
    retain: bool = True


Received = tuple[str, bytes]


class MqttLink:
    """One paho client: connect with a timeout, subscribe on every (re)connect, publish QoS 1.

    Messages arrive on `inbox` as (topic, payload); `on_connect` is called (from paho's
    thread: keep it short) after every successful connect, to re-announce state."""

    def __init__(self, broker: BrokerUrl, client_id: str, subscriptions: Sequence[str] = (),
                 will: Will | None = None,
                 on_connect: Callable[[], None] | None = None) -> None:
        self.broker = broker
        self.inbox: queue.Queue[Received] = queue.Queue(maxsize=MAX_INBOX)
        self.dropped = 0
        self._subs = list(subscriptions)
        self._connected = threading.Event()
        self._on_connect_hook = on_connect
        self._client = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=client_id,
                                   protocol=mqtt.MQTTv311, clean_session=True)
        self._client.connect_timeout = CONNECT_TIMEOUT_S
        self._client.reconnect_delay_set(min_delay=1, max_delay=2)
        if will is not None:
            self._client.will_set(will.topic, will.payload, qos=1, retain=will.retain)
        self._client.on_connect = self._on_connect
        self._client.on_disconnect = self._on_disconnect
        self._client.on_message = self._on_message

    def _on_connect(self, client: mqtt.Client, userdata: object, flags: object,
                    reason: mqtt.ReasonCode, properties: object) -> None:
        if reason.is_failure:
            return
        for sub in self._subs:
            client.subscribe(sub, qos=1)
        self._connected.set()
        if self._on_connect_hook is not None:
            self._on_connect_hook()

    def _on_disconnect(self, client: mqtt.Client, userdata: object, flags: object,
                       reason: mqtt.ReasonCode, properties: object) -> None:
        self._connected.clear()

    def _on_message(self, client: mqtt.Client, userdata: object,
                    msg: mqtt.MQTTMessage) -> None:
        if len(msg.payload) > MAX_MESSAGE_BYTES:
            self.dropped += 1
            return
        try:
            self.inbox.put_nowait((msg.topic, bytes(msg.payload)))
        except queue.Full:
            self.dropped += 1

    @property
    def connected(self) -> bool:
        return self._connected.is_set()

    def start(self, timeout: float = CONNECT_TIMEOUT_S) -> None:
        """Connect and start the network thread; `BrokerUnreachable` after `timeout`."""
        try:
            self._client.connect(self.broker.host, self.broker.port, keepalive=KEEPALIVE_S)
        except OSError as exc:
            raise BrokerUnreachable(f"no MQTT broker at {self.broker}: {exc}") from None
        self._client.loop_start()
        if not self._connected.wait(timeout):
            self._client.loop_stop()
            raise BrokerUnreachable(f"no MQTT broker at {self.broker}: no CONNACK within "
                                    f"{timeout:g} s")

    def publish(self, topic: str, payload: bytes, retain: bool = False) -> None:
        """QoS 1; while the broker is away paho queues it (bounded by its own queue)."""
        self._client.publish(topic, payload, qos=1, retain=retain)

    def publish_wait(self, topic: str, payload: bytes, retain: bool = False,
                     timeout: float = PUBLISH_TIMEOUT_S) -> bool:
        """Publish and wait up to `timeout` for the broker's PUBACK; False if none came."""
        info = self._client.publish(topic, payload, qos=1, retain=retain)
        try:
            info.wait_for_publish(timeout)
        except (RuntimeError, ValueError):
            return False
        return info.is_published()

    def stop(self) -> None:
        """Disconnect in order (no last will) and stop the network thread."""
        self._client.disconnect()
        self._client.loop_stop()

    def kill(self) -> None:
        """Drop the socket without DISCONNECT (the broker then sends the last will): tests."""
        sock = self._client.socket()
        if sock is not None:
            sock.close()
        self._client.loop_stop()


__all__ = ["BrokerUrl", "CONNECT_TIMEOUT_S", "MqttLink", "PUBLISH_TIMEOUT_S", "Will",
           "parse_broker"]
