"""`antfleet vda5050-bridge`: the fleet's robots as VDA 5050 AGVs on an MQTT broker."""

from __future__ import annotations

import argparse

from antfleet.common_args import add_bus_args, check_clock_args, fleet_config, session_settings
from antfleet.signals import stop_event


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "vda5050-bridge", help="connect VDA 5050 AGVs on an MQTT broker to the fleet",
        description="A Zenoh client of the fleet and an MQTT client of the broker: each "
                    "robot of the config is the AGV uagv/v2/<manufacturer>/<serialNumber> "
                    "(robots.vda5050 in the config; default antfleet/<robot id>). Plans "
                    "become orders (base released as the reservations grant; a dropped "
                    "task or a changed base is a cancelOrder first), state becomes "
                    "robots/<id>/state; a robot is live while its AGV is ONLINE and its "
                    "factsheet fits the config (a misfit is refused, logged by field). "
                    "SIGINT/SIGTERM stop it cleanly (exit 0); no broker or router within "
                    "--connect-timeout exits 3.")
    p.add_argument("--broker", required=True, metavar="mqtt://HOST:PORT",
                   help="the MQTT broker (port 1883 when omitted)")
    p.add_argument("--config", metavar="fleet.toml", default=None,
                   help="fleet config (default: the built-in fleet)")
    add_bus_args(p)
    p.add_argument("--connect-timeout", type=float, default=10.0, metavar="S",
                   help="give up on the broker or the router after this many wall s")
    p.add_argument("--epoch", type=float, default=None, metavar="UNIX_SECONDS",
                   help="fleet epoch (default: from the first fleet/status)")
    p.add_argument("--speed", type=float, default=None,
                   help="fleet speed factor (default: the config's, or fleet/status's)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from antfleet.cli import CliError
    from vda5050_bridge.mqtt import parse_broker
    from vda5050_bridge.service import BridgeOptions, run_bridge

    config = fleet_config(args)
    check_clock_args(args)
    if not 0 < args.connect_timeout <= 3600:
        raise CliError(f"--connect-timeout must be in (0, 3600] s (got {args.connect_timeout:g})")
    opts = BridgeOptions(config=config, settings=session_settings(args, config.endpoint),
                         broker=parse_broker(args.broker),
                         connect_timeout_s=args.connect_timeout, epoch=args.epoch,
                         speed=args.speed)
    return run_bridge(opts, stop_event())
