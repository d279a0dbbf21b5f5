"""`antfleet web`: the live dashboard of a running fleet, in a browser."""

from __future__ import annotations

import argparse

from antfleet.cli import CliError
from antfleet.cmd_client import add_client_arg
from antfleet.common_args import add_bus_args, watcher_context
from antfleet.signals import stop_event


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "web", help="serve a live dashboard of the fleet (map, orders, KPIs) on localhost",
        description="A Zenoh client of the fleet that serves a web page: the map with the "
        "robots and their plans, the orders, KPIs and events, live. Read-only unless "
        "--allow-submit, which adds a submit form and cancel buttons (through FleetClient, "
        "as --client). Nothing is fetched from the internet.")
    p.add_argument("--listen", default="127.0.0.1:8080", metavar="HOST:PORT",
                   help="where the page is served (port 0: any free port)")
    p.add_argument("--allow-submit", action="store_true",
                   help="let the page submit and cancel orders")
    p.add_argument("--config", metavar="fleet.toml", default=None,
                   help="fleet config (gives the robots' footprints and the fleet name)")
    add_client_arg(p)
    add_bus_args(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from antfleet.web.server import WebError, WebOptions, serve
    from schemas.keys import check_id

    config, fleet, settings = watcher_context(args)
    opts = WebOptions(settings=settings, fleet=fleet, listen=args.listen,
                      allow_submit=args.allow_submit,
                      client_id=check_id(args.client, "--client"), config=config)
    try:
        return serve(opts, stop_event(), say=lambda line: print(line, flush=True))
    except WebError as exc:
        raise CliError(str(exc)) from None
