"""`antfleet router`: the embedded Zenoh router for one machine."""

from __future__ import annotations

import argparse

from antfleet.router import DEFAULT_LISTEN, run_router


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("router", help="run the embedded Zenoh router (a session in router mode)")
    p.add_argument("--listen", metavar="ENDPOINT", action="append", default=None,
                   help="endpoint to listen on, repeatable (default: the --zenoh-config "
                        f"file's listen endpoints if it sets them, else {DEFAULT_LISTEN}, "
                        "this host only; other hosts: e.g. tls/0.0.0.0:7447 with the "
                        "mTLS + access-control config of deploy/secure/)")
    p.add_argument("--zenoh-config", metavar="FILE", default=None)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    return run_router(args.listen, args.zenoh_config)
