"""One exception tree for the bridge and the VDA 5050 agent processes."""

from __future__ import annotations


class BridgeError(Exception):
    """Base of every error the bridge or the VDA agent raises on purpose."""


class BadBrokerUrl(BridgeError):
    """`--broker`/`--vda5050` is not `mqtt://HOST:PORT`."""


class BrokerUnreachable(BridgeError):
    """No MQTT broker answered (TCP connect or CONNACK) within the timeout."""


class RouterUnreachable(BridgeError):
    """No Zenoh router within the connect timeout."""


__all__ = ["BadBrokerUrl", "BridgeError", "BrokerUnreachable", "RouterUnreachable"]
