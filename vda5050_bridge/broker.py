"""A pure-Python MQTT broker for trials and tests: `amqtt` on one loopback port.

What `antfleet mqtt-broker` runs, and what `up --vda5050` starts when Debian's
mosquitto is not installed. amqtt runs in this process's asyncio loop, in the main
thread; the stop event (SIGINT/SIGTERM, or the parent gone) makes it shut down in
order: clients are disconnected, the listener closed. Nothing is persisted, so a
restart starts with no retained messages, as mosquitto with `persistence false`.
Anonymous clients are allowed, so it listens on loopback unless told otherwise.
"""

from __future__ import annotations

import asyncio
import logging
import sys
import threading
from typing import Any

from vda5050_bridge.errors import BridgeError

POLL_S = 0.1  # how often the loop looks at the stop event


class BrokerMissing(BridgeError):
    """amqtt is not installed."""


def amqtt_available() -> bool:
    import importlib.util

    return importlib.util.find_spec("amqtt") is not None


def amqtt_config(host: str, port: int) -> dict[str, Any]:
    """One TCP listener, anonymous clients, no $SYS topics (nothing but the fleet's)."""
    return {"listeners": {"default": {"type": "tcp", "bind": f"{host}:{port}"}},
            "plugins": {"amqtt.plugins.authentication.AnonymousAuthPlugin":
                        {"allow_anonymous": True}}}


def _check_free(host: str, port: int) -> None:
    import socket

    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except OSError as exc:
        raise BridgeError(f"cannot listen on {host}:{port}: {exc}") from None
    family, kind, proto, _, addr = infos[0]
    with socket.socket(family, kind, proto) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as asyncio's server does
        try:
            s.bind(addr)
        except OSError as exc:
            raise BridgeError(f"cannot listen on {host}:{port}: "
                              f"{exc.strerror or exc}") from None


def run_amqtt(host: str, port: int, stop: threading.Event) -> int:
    """Serve MQTT 3.1.1 on host:port until `stop` is set; raises `BrokerMissing` or
    `BridgeError` (the port taken, a bad address) at start."""
    try:
        from amqtt import __version__ as version
        from amqtt.broker import Broker
        from amqtt.errors import BrokerError
    except ImportError:
        raise BrokerMissing("amqtt is not installed (pip install amqtt)") from None
    _check_free(host, port)  # amqtt itself would log a traceback for a port taken
    # amqtt logs every connection at INFO; warnings and errors are worth a line.
    logging.basicConfig(level=logging.WARNING, stream=sys.stderr,
                        format="antfleet mqtt-broker: %(name)s: %(message)s")

    async def serve() -> None:
        broker = Broker(amqtt_config(host, port))
        try:
            await broker.start()
        except (BrokerError, OSError) as exc:
            raise BridgeError(f"amqtt could not listen on {host}:{port}: {exc}") from None
        print(f"antfleet mqtt-broker: amqtt {version} on mqtt://{host}:{port}",
              file=sys.stderr, flush=True)
        while not stop.is_set():
            await asyncio.sleep(POLL_S)
        await broker.shutdown()

    asyncio.run(serve())
    print("antfleet mqtt-broker: stopped", file=sys.stderr, flush=True)
    return 0


__all__ = ["BrokerMissing", "amqtt_available", "amqtt_config", "run_amqtt"]
