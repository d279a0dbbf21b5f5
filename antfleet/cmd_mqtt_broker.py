"""`antfleet mqtt-broker`: a pure-Python MQTT broker (amqtt) for VDA 5050 trials."""

from __future__ import annotations

import argparse

from antfleet.signals import stop_event

DEFAULT_LISTEN = "127.0.0.1:1883"


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "mqtt-broker", help="a pure-Python MQTT broker (amqtt) for VDA 5050 trials",
        description="amqtt on one address, anonymous clients, nothing persisted: what "
                    "`up --vda5050` starts when Debian's mosquitto is not installed. For "
                    "trials and tests; a real site runs its own broker. SIGINT/SIGTERM "
                    "stop it cleanly (exit 0).")
    p.add_argument("--listen", default=DEFAULT_LISTEN, metavar="HOST:PORT",
                   help="address to serve MQTT on (anonymous: keep it on loopback)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from antfleet.cli import CliError
    from vda5050_bridge.broker import run_amqtt

    host, _, port = args.listen.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise CliError(f"--listen {args.listen!r} is not HOST:PORT")
    return run_amqtt(host.strip("[]"), int(port), stop_event())
