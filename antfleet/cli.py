"""The `antfleet` command line: parse, call one library function, print, return an exit code.

Each subcommand lives in its own `antfleet.cmd_*` module exposing
`register(subparsers)`; the parser sets `func(args) -> int`.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from antfleet import __version__

# Order is the order of `antfleet --help`.
COMMAND_MODULES = [
    "antfleet.cmd_schemas",
    "antfleet.cmd_map",
    "antfleet.cmd_router",
    "antfleet.cmd_dispatcher",
    "antfleet.cmd_record",
    "antfleet.cmd_log",
    "antfleet.cmd_analyze",
    "antfleet.cmd_demo",
    "antfleet.cmd_up",
    "antfleet.cmd_client",
    "antfleet.cmd_plan",
    "antfleet.cmd_agent",
    "antfleet.cmd_bench",
]


class CliError(Exception):
    """Raised by a subcommand for a one-line failure message (exit 1)."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="antfleet",
        description="Multi-robot fleet dispatcher over Zenoh with ACO planning and MCAP logs.",
    )
    parser.add_argument("--version", action="version", version=f"antfleet {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    from antfleet.launcher import LaunchError
    from dispatcher.client import ClientError
    from fleetlog.errors import FleetLogError
    from planner.errors import PlannerError
    from schemas.errors import SchemaError

    try:
        return int(args.func(args))
    except (CliError, SchemaError, PlannerError, ClientError, FleetLogError, LaunchError,
            OSError) as exc:
        print(f"antfleet {args.command}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
