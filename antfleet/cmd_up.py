"""`antfleet up`: one command runs a fleet on this machine until Ctrl-C."""

from __future__ import annotations

import argparse
import queue
import sys
import tempfile
import threading
import time
from pathlib import Path

from antfleet.cmd_client import format_fleet_status
from antfleet.fleetconf import effective_config, write_config
from antfleet.launcher import FleetProcesses, LaunchPlan
from antfleet.signals import stop_event
from schemas.errors import SchemaError
from schemas.fleet import FleetStatus
from schemas.keys import FleetKeys
from schemas.transport import SessionSettings, open_session

EXIT_CHILD_DIED = 1


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("up", help="start router, dispatcher, agents and recorder; Ctrl-C stops")
    p.add_argument("--config", default=None, help="fleet TOML (default: built-in paper fleet)")
    p.add_argument("--robots", type=int, default=None, metavar="N", help="number of agents")
    p.add_argument("--speed", type=float, default=None, metavar="X", help="fleet speed factor")
    p.add_argument("--record", default=None, metavar="RUN.mcap", help="record the bus to MCAP")
    p.add_argument("--connect", default=None, metavar="ENDPOINT",
                   help="use this existing router instead of starting the embedded one")
    p.add_argument("--listen", default=None, metavar="ENDPOINT",
                   help="embedded router endpoint (default: the config's endpoint)")
    p.add_argument("--zenoh-config", default=None, metavar="FILE",
                   help="one Zenoh config for every child")
    p.add_argument("--zenoh-config-dir", default=None, metavar="DIR",
                   help="per-identity configs from deploy/secure/gen_acl.py (TLS + ACL)")
    p.add_argument("--run-dir", default=None, metavar="DIR",
                   help="where child logs, the journal and the effective config go")
    p.add_argument("--quiet", action="store_true", help="no live status view")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    if args.robots is not None and args.robots < 1:
        raise SchemaError(f"--robots must be >= 1 (got {args.robots})")
    cfg = effective_config(args.config, args.robots, args.speed)
    run_dir = Path(args.run_dir or tempfile.mkdtemp(prefix="antfleet-up-"))
    plan = LaunchPlan(
        config=cfg, config_path=write_config(cfg, run_dir), run_dir=run_dir,
        endpoint=args.connect or args.listen or cfg.endpoint,
        embedded_router=args.connect is None,
        record=Path(args.record) if args.record else None, zenoh_config=args.zenoh_config,
        zenoh_config_dir=Path(args.zenoh_config_dir) if args.zenoh_config_dir else None)
    stop = stop_event(grace_s=None)  # fleet.stop() bounds each child's shutdown itself
    fleet = FleetProcesses(plan)
    print(f"antfleet up: {len(cfg.robots)} robots, speed x{cfg.speed:g}, bus {plan.endpoint}, "
          f"logs in {run_dir}", flush=True)
    fleet.start()
    died: list[str] = []
    try:
        died = _watch(fleet, plan, stop, quiet=args.quiet)
    finally:
        codes = fleet.stop()
    bad = {n: c for n, c in codes.items() if c not in (0, -2, 130) and n not in died}
    for name in died:
        print(f"antfleet up: {name} died (exit {codes.get(name)}); see {run_dir}", flush=True)
    for name, code in bad.items():
        print(f"antfleet up: {name} exited with {code} on shutdown; see {run_dir}", flush=True)
    if plan.record:
        print(f"antfleet up: recorded {plan.record}", flush=True)
    print("antfleet up: stopped", flush=True)
    return EXIT_CHILD_DIED if died or bad else 0


def _offer(box: queue.Queue[bytes], item: bytes) -> None:
    """Enqueue from a zenoh callback without ever blocking it (drop when the view lags)."""
    try:
        box.put_nowait(item)
    except queue.Full:
        pass


def _watch(fleet: FleetProcesses, plan: LaunchPlan, stop: threading.Event,
           quiet: bool) -> list[str]:
    """Show the live status until Ctrl-C; report children that die. Returns their names."""
    box: queue.Queue[bytes] = queue.Queue(maxsize=16)
    reported: set[str] = set()
    tty = sys.stdout.isatty()
    conf = fleet.zenoh_config_for("client")
    settings = SessionSettings(connect=(plan.endpoint,), config_file=conf)
    with open_session(settings) as session:
        sub = session.declare_subscriber(
            FleetKeys(plan.config.fleet).fleet_status(),
            lambda s: _offer(box, s.payload.to_bytes()))
        last_print = 0.0
        while not stop.is_set():
            for c in fleet.died():
                if c.name not in reported:
                    reported.add(c.name)
                    code = c.proc.returncode if c.proc else None
                    print(f"antfleet up: child {c.name} died (exit {code}), log {c.log_path}",
                          flush=True)
            try:
                data = box.get(timeout=0.25)
            except queue.Empty:
                continue
            if quiet:
                continue
            try:
                st = FleetStatus.from_bytes(data)
            except SchemaError:
                continue
            now = time.monotonic()
            if tty:
                sys.stdout.write("\x1b[H\x1b[2J" + format_fleet_status(st) + "\n")
                sys.stdout.flush()
            elif now - last_print >= 5.0:
                print(format_fleet_status(st), flush=True)
                last_print = now
        sub.undeclare()
    return sorted(reported)
