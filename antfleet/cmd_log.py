"""`antfleet log info|recover`: inspect a run file, or rewrite a cut one whole."""

from __future__ import annotations

import argparse

from antfleet.cli import CliError


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("log", help="inspect or recover MCAP run files")
    lsub = p.add_subparsers(dest="log_command", metavar="ACTION", required=True)
    info = lsub.add_parser("info", help="topics, counts, rates and time range of a run")
    info.add_argument("run", metavar="RUN.mcap")
    info.set_defaults(func=_info)
    rec = lsub.add_parser("recover", help="rewrite a run cut by a crash as a complete file")
    rec.add_argument("src", metavar="IN")
    rec.add_argument("dst", metavar="OUT")
    rec.set_defaults(func=_recover)


def _info(args: argparse.Namespace) -> int:
    from fleetlog.errors import FleetLogError
    from fleetlog.reader import format_info, run_info

    try:
        print(format_info(run_info(args.run)))
    except FleetLogError as exc:
        raise CliError(str(exc)) from None
    return 0


def _recover(args: argparse.Namespace) -> int:
    from fleetlog.errors import FleetLogError
    from fleetlog.recover import recover

    try:
        r = recover(args.src, args.dst)
    except FleetLogError as exc:
        raise CliError(str(exc)) from None
    print(f"recovered {r.messages} messages on {r.channels} channels "
          f"({r.used_bytes} of {r.input_bytes} bytes used; {r.reason}; "
          f"{r.bad_chunks} damaged chunks, {r.orphans} messages without channel) -> {args.dst}")
    return 0
