"""The `antfleet` command line: parse, call one library function, print, return an exit code.

Each subcommand lives in its own `antfleet.cmd_*` module exposing
`register(subparsers)`; the parser sets `func(args) -> int`.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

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
    "antfleet.cmd_web",
    "antfleet.cmd_live",
    "antfleet.cmd_client",
    "antfleet.cmd_plan",
    "antfleet.cmd_agent",
    "antfleet.cmd_vda5050_bridge",
    "antfleet.cmd_mqtt_broker",
    "antfleet.cmd_bench",
    "antfleet.cmd_warmup",
]


# One exit-code table for every command (the README has it).
EXIT_OK = 0
EXIT_INPUT = 1  # usage or input error: a bad flag, file, field or value
EXIT_REFUSED = 2  # the fleet refused the request, or an order it followed did not complete
EXIT_UNREACHABLE = 3  # no router or no dispatcher reachable, or a wait timed out
EXIT_INTERRUPTED = 130  # Ctrl-C on a client command


class CliError(Exception):
    """Raised by a subcommand for a one-line failure message (exit 1)."""


class DefaultsFormatter(argparse.HelpFormatter):
    """Every option's help states its default, unless it already says it."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "default" in text or action.default is argparse.SUPPRESS or not action.option_strings:
            return text
        if isinstance(action, argparse._StoreTrueAction | argparse._StoreFalseAction):
            return f"{text} (default: {'on' if action.default else 'off'})".strip()
        if isinstance(action, argparse._HelpAction | argparse._VersionAction):
            return text
        if action.default is None:
            return f"{text} (default: none)".strip()
        return f"{text} (default: %(default)s)".strip()


class Parser(argparse.ArgumentParser):
    """argparse with usage errors on exit 1 (argparse's own 2 is our "refused").

    Subcommand parsers are of this class too, and take its help formatter."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", DefaultsFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        self.print_usage(sys.stderr)
        self.exit(EXIT_INPUT, f"{self.prog}: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="antfleet",
        description="Multi-robot fleet dispatcher over Zenoh with ACO planning and MCAP logs.",
    )
    parser.add_argument("--version", action="version", version=f"antfleet {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    try:
        parser = build_parser()  # imports every command's module: Ctrl-C may land here
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, or a usage error (already printed)
        return int(exc.code or 0)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_INPUT
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    except Exception as exc:
        code, lines = describe(exc)
        if code is None:
            raise
        for line in lines:
            print(f"antfleet {args.command}: {line}", file=sys.stderr)
        return code


def describe(exc: BaseException) -> tuple[int | None, list[str]]:
    """The exit code and the lines to print for an error; (None, []) if not ours."""
    from pydantic import ValidationError

    from antfleet.launcher import LaunchError
    from dispatcher.client import Refused, Unreachable
    from dispatcher.errors import DispatcherError
    from fleetlog.errors import FleetLogError
    from planner.errors import PlannerError
    from schemas.common import format_errors
    from schemas.errors import DecodeError, SchemaError
    from vda5050_bridge.errors import BridgeError, BrokerUnreachable, RouterUnreachable

    if isinstance(exc, ValidationError):
        return EXIT_INPUT, format_errors(exc)
    if isinstance(exc, DecodeError):
        return EXIT_INPUT, [f"{exc.what}: {p}" for p in exc.problems]
    if isinstance(exc, Refused):
        return EXIT_REFUSED, [str(exc)]
    if isinstance(exc, Unreachable | BrokerUnreachable | RouterUnreachable):
        return EXIT_UNREACHABLE, [str(exc)]
    if isinstance(exc, CliError | SchemaError | PlannerError | DispatcherError | FleetLogError
                  | LaunchError | BridgeError | OSError | ValueError):
        return EXIT_INPUT, [str(exc)]
    return None, []


if __name__ == "__main__":
    sys.exit(main())
