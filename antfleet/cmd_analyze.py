"""`antfleet analyze`: the paper's metrics and fleet KPIs of a recorded run."""

from __future__ import annotations

import argparse

from antfleet.cli import CliError


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("analyze", help="KPIs, CSV exports and plots of an MCAP run")
    p.add_argument("run", metavar="RUN.mcap")
    p.add_argument("--json", action="store_true", help="print the whole analysis as JSON")
    p.add_argument("--csv", metavar="DIR", default=None, help="write CSV tables into DIR")
    p.add_argument("--plot", metavar="DIR", default=None, help="write PNG figures into DIR")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from fleetlog.analyze import analyze, format_analysis, load_run, to_json, write_csv
    from fleetlog.errors import FleetLogError

    try:
        run = load_run(args.run)
        result = analyze(run)
        print(to_json(result) if args.json else format_analysis(result))
        written: list[str] = []
        if args.csv:
            written += write_csv(result, args.csv)
        if args.plot:
            from fleetlog.plots import write_plots

            written += write_plots(run, result, args.plot)
    except FleetLogError as exc:
        raise CliError(str(exc)) from None
    if written and not args.json:
        print("wrote " + ", ".join(written))
    return 0
