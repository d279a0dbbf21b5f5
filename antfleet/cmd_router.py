"""`antfleet router`: the embedded Zenoh router for one machine."""

from __future__ import annotations

import argparse

from antfleet.router import run_router
from schemas.config import DEFAULT_ENDPOINT


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("router", help="run the embedded Zenoh router (a session in router mode)")
    p.add_argument("--listen", metavar="ENDPOINT", action="append", default=None,
                   help=f"endpoint to listen on, repeatable (default {DEFAULT_ENDPOINT})")
    p.add_argument("--zenoh-config", metavar="FILE", default=None)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    # With a config file and no --listen, the file's endpoints (e.g. tls/...) stand.
    listen = args.listen or ([] if args.zenoh_config else [DEFAULT_ENDPOINT])
    return run_router(tuple(listen), args.zenoh_config)
