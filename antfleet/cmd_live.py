"""`antfleet live`: the running fleet in Foxglove (or Lichtblick), over a WebSocket."""

from __future__ import annotations

import argparse

from antfleet.cli import CliError
from antfleet.common_args import add_bus_args, watcher_context
from antfleet.signals import stop_event


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    from antfleet.live import DEFAULT_LISTEN

    p = sub.add_parser(
        "live", help="serve the fleet live to Foxglove or Lichtblick (a Foxglove WebSocket)",
        description="A Zenoh client of the fleet that serves a Foxglove WebSocket "
        "(foxglove-sdk, subprotocol foxglove.sdk.v1) with the channels a run file of "
        "`antfleet record` has, derived by the same code: every bus topic as JSON with its "
        "JSON Schema, and /foxglove/map, /foxglove/robots, /foxglove/tf, "
        "/foxglove/plans/<robot>. Open it in Foxglove or Lichtblick: Open connection > "
        "Foxglove WebSocket > the ws:// URL it prints. Read-only.")
    p.add_argument("--listen", default=DEFAULT_LISTEN, metavar="HOST:PORT",
                   help="where the WebSocket server listens (port 0: any free port)")
    p.add_argument("--config", metavar="fleet.toml", default=None,
                   help="fleet config (gives the robots' footprints and the fleet name)")
    add_bus_args(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from antfleet.live import LiveError, LiveOptions, parse_listen, serve

    config, fleet, settings = watcher_context(args)
    try:
        parse_listen(args.listen)
        opts = LiveOptions(settings=settings, fleet=fleet, listen=args.listen, config=config)
        return serve(opts, stop_event(), say=lambda line: print(line, flush=True))
    except LiveError as exc:
        raise CliError(str(exc)) from None
