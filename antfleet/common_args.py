"""Arguments every bus-connected command takes the same way."""

from __future__ import annotations

import argparse

from schemas.config import DEFAULT_ENDPOINT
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
