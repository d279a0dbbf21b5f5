"""`antfleet dispatcher`: order intake, ACO planning and plans for the fleet, over Zenoh."""

from __future__ import annotations

import argparse
from pathlib import Path

from antfleet.cli import CliError
from antfleet.common_args import add_bus_args, check_clock_args, fleet_config, session_settings
from antfleet.etcd_args import add_etcd_security_args, etcd_security, given
from antfleet.signals import stop_event


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("dispatcher", help="run the dispatcher (orders in, plans out)")
    p.add_argument("--config", metavar="fleet.toml", default=None,
                   help="fleet config (default: the built-in fleet, the paper's map, 4 robots)")
    add_bus_args(p)
    p.add_argument("--journal", metavar="PATH|etcd[s]://HOST:PORT[,...]/PREFIX", default=None,
                   help="SQLite journal to resume from and write to (default: none, in "
                        "memory); or an etcd cluster: the journal on etcd, with leader "
                        "election and fencing (hot standby: see --standby); etcds:// over "
                        "TLS (--etcd-ca, and --etcd-cert/--etcd-key, --etcd-user)")
    p.add_argument("--standby", action="store_true",
                   help="with an etcd journal: while another dispatcher leads the fleet, "
                        "follow its journal as a hot standby and take over when its lease "
                        "expires (without it: lead, or refuse to start)")
    add_etcd_security_args(p)
    p.add_argument("--epoch", type=float, default=None, metavar="UNIX_SECONDS",
                   help="fleet epoch (default: the journal's, else now)")
    p.add_argument("--speed", type=float, default=None,
                   help="fleet speed factor (default: the journal's, else the config's)")
    p.add_argument("--seed", type=int, default=0, help="planner seed (default 0)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from dispatcher.etcd_client import EtcdError, is_etcd_url, parse_etcd_url
    from dispatcher.etcd_security import PLAIN, EtcdConfigError
    from dispatcher.ha import LeaderConflict, LostLeadership, run_ha_dispatcher
    from dispatcher.journal import JournalError
    from dispatcher.service import (
        DispatcherConflict,
        DispatcherOptions,
        PlannerStartError,
        run_dispatcher,
    )

    config = fleet_config(args)
    check_clock_args(args)
    ha = is_etcd_url(args.journal)
    if args.standby and not ha:
        raise CliError("--standby needs an etcd journal: --journal etcd://HOST:PORT/PREFIX")
    if given(args) and not ha:
        raise CliError(f"{', '.join(given(args))}: only with an etcds:// journal")
    security = PLAIN
    try:
        if ha:  # a bad URL or TLS option is refused before anything loads
            security = etcd_security(args, parse_etcd_url(args.journal).tls)
    except (EtcdError, EtcdConfigError) as exc:
        raise CliError(str(exc)) from None
    opts = DispatcherOptions(
        config=config, settings=session_settings(args, config.endpoint), journal=args.journal,
        epoch=args.epoch, speed=args.speed,
        base_dir=Path(args.config).parent if args.config else None, seed=args.seed)
    stop = stop_event()
    try:
        if ha:
            return run_ha_dispatcher(opts, args.standby, stop, security)
        return run_dispatcher(opts, stop)
    except (JournalError, DispatcherConflict, EtcdError, EtcdConfigError, LeaderConflict,
            LostLeadership) as exc:
        raise CliError(str(exc)) from None
    except PlannerStartError as exc:
        if stop.is_set():  # asked to stop before it served: a clean stop
            print(f"antfleet dispatcher: {exc}", flush=True)
            return 0
        raise CliError(str(exc)) from None
