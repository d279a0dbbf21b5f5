"""`antfleet record`: write every message of the fleet to an MCAP run file."""

from __future__ import annotations

import argparse

from antfleet.cli import CliError
from antfleet.common_args import add_bus_args, watcher_context
from antfleet.signals import stop_event


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "record", help="record the fleet's bus traffic to an MCAP file",
        description="Record everything under antfleet/<fleet>/** and its liveliness tokens. "
        "A payload that is not JSON is kept raw; order statuses share one channel and keys "
        "beyond the channel cap share the keyed one (readers get them back under their keys). "
        "A backlog beyond the queue bound (10,000 samples or 64 MiB) is dropped and counted "
        "by topic class: the last line and `antfleet log info` say how many.")
    p.add_argument("--out", required=True, metavar="RUN.mcap", help="run file to write")
    add_bus_args(p)
    p.add_argument("--config", metavar="fleet.toml", default=None,
                   help="fleet config (stored in the file; gives footprints and the fleet name)")
    p.add_argument("--epoch", type=float, default=None, metavar="UNIX_SECONDS",
                   help="fleet epoch (default: from the first fleet/status)")
    p.add_argument("--speed", type=float, default=None, help="fleet speed factor")
    p.add_argument("--flush", type=float, default=0.5, metavar="SECONDS",
                   help="close a chunk at least this often (bounds what a crash loses)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from fleetlog.errors import FleetLogError
    from fleetlog.recorder import RecorderOptions, record
    from schemas.fleet import FleetClock

    config, fleet, settings = watcher_context(args)
    clock = None
    if args.epoch is not None:
        clock = FleetClock(epoch=args.epoch, speed=args.speed or (config.speed if config else 1.0))
    if args.flush <= 0:
        raise CliError(f"--flush must be > 0 (got {args.flush:g})")
    opts = RecorderOptions(out=args.out, fleet=fleet, config=config, clock=clock,
                           flush_period_s=args.flush)
    try:
        record(settings, opts, stop_event(), progress=lambda line: print(line, flush=True))
    except FleetLogError as exc:
        raise CliError(str(exc)) from None
    return 0
