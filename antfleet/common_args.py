"""Arguments every bus-connected command takes the same way."""

from __future__ import annotations

import argparse

from schemas.config import DEFAULT_ENDPOINT, FleetConfig, default_fleet, load_fleet_config
from schemas.keys import check_id
from schemas.transport import Mode, SessionSettings


def add_bus_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--connect", metavar="ENDPOINT", default=None,
                        help=f"Zenoh router endpoint (default {DEFAULT_ENDPOINT})")
    parser.add_argument("--zenoh-config", metavar="FILE", default=None,
                        help="Zenoh JSON5 config file (TLS, access control, ...)")
    parser.add_argument("--fleet", default=None,
                        help="fleet name (default: from config, else 'default')")


def session_settings(args: argparse.Namespace, default_endpoint: str = DEFAULT_ENDPOINT,
                     mode: Mode = "client") -> SessionSettings:
    """Settings from `--connect` / `--zenoh-config`.

    An explicit `--connect` always wins; with only a config file, the file's own
    endpoints (e.g. `tls/...`) are kept; with neither, the default endpoint.
    """
    if args.connect:
        connect: tuple[str, ...] = (args.connect,)
    elif args.zenoh_config:
        connect = ()
    else:
        connect = (default_endpoint,)
    return SessionSettings(mode=mode, connect=connect, config_file=args.zenoh_config)


def fleet_config(args: argparse.Namespace) -> FleetConfig:
    """`--config` (or the built-in fleet), with `--fleet` overriding its name."""
    config = load_fleet_config(args.config) if args.config else default_fleet()
    if args.fleet:
        config = config.model_copy(update={"fleet": check_id(args.fleet, "--fleet")})
    return config


def watcher_context(args: argparse.Namespace
                    ) -> tuple[FleetConfig | None, str, SessionSettings]:
    """For commands that only watch a fleet (record, web, live): the `--config` if given
    (none is needed), the fleet's name (`--fleet`, else the config's, else 'default';
    checked) and the session settings (the config's endpoint as the default)."""
    config = load_fleet_config(args.config) if args.config else None
    fleet = check_id(args.fleet or (config.fleet if config else "default"), "--fleet")
    endpoint = config.endpoint if config else None
    settings = session_settings(args, endpoint) if endpoint else session_settings(args)
    return config, fleet, settings


def check_clock_args(args: argparse.Namespace) -> None:
    """Refuse a `--speed` or `--epoch` no fleet clock could have, naming the flag."""
    from antfleet.cli import CliError

    if args.speed is not None and not 0 < args.speed <= 1000:
        raise CliError(f"--speed must be in (0, 1000] (got {args.speed:g})")
    if args.epoch is not None and not args.epoch > 0:
        raise CliError(f"--epoch must be a positive unix time (got {args.epoch:g})")
