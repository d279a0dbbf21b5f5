"""`antfleet up`: one command runs a fleet on this machine until Ctrl-C."""

from __future__ import annotations

import argparse
import queue
import re
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

from antfleet.acl import client_identity
from antfleet.cmd_client import format_fleet_status
from antfleet.etcd_args import add_etcd_security_args, etcd_security, given, security_argv
from antfleet.fleetconf import effective_config, write_config
from antfleet.launcher import BROKERS, FleetProcesses, LaunchError, LaunchPlan
from antfleet.readiness import last_lines, wait_fleet_ready
from antfleet.signals import stop_event
from dispatcher.client import CONNECT_TIMEOUT_S, FleetClient
from fleetbus import open_session
from schemas.config import FleetConfig
from schemas.errors import SchemaError
from schemas.fleet import FleetStatus
from schemas.keys import FleetKeys, check_id
from schemas.transport import SessionSettings

EXIT_CHILD_DIED = 1


class Stopped(Exception):
    """Ctrl-C (or SIGTERM/SIGHUP) came before the fleet was ready."""

SERVICES = ("router", "dispatcher", "recorder")  # without one of these the fleet is not whole
LIVELINESS_QUERY_S = 2.0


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
    p.add_argument("--fleet", default=None, help="fleet name (default: the config's)")
    p.add_argument("--keep-going", action="store_true",
                   help="keep the fleet running when its router, dispatcher or recorder dies")
    p.add_argument("--quiet", action="store_true", help="no live status view")
    add_web_args(p)
    from antfleet.live import DEFAULT_LISTEN as LIVE_LISTEN

    p.add_argument("--live", nargs="?", const=LIVE_LISTEN, default=None, metavar="HOST:PORT",
                   help="also serve the fleet to Foxglove or Lichtblick (`antfleet live`; "
                   f"{LIVE_LISTEN} when no address is given)")
    p.add_argument("--vda5050", nargs="?", const=START_BROKER, default=None,
                   metavar="mqtt://HOST:PORT",
                   help="run the robots as VDA 5050 agents behind `antfleet vda5050-bridge` "
                        "on this MQTT broker; without a value, start one on a free loopback "
                        "port (see --vda5050-broker)")
    p.add_argument("--vda5050-broker", choices=["auto", *BROKERS], default="auto",
                   help="the broker `--vda5050` starts: Debian's mosquitto, or pip's amqtt "
                        "(`antfleet mqtt-broker`); auto: mosquitto when installed")
    p.add_argument("--ha", type=int, default=0, metavar="N",
                   help="run N dispatchers on an etcd journal: one leads, the others stand "
                        "by and take over when it dies (starts a 3-member etcd cluster on "
                        "loopback unless --etcd names one)")
    p.add_argument("--etcd", default=None, metavar="etcd[s]://HOST:PORT[,...]/PREFIX",
                   help="with --ha: the etcd journal to use instead of a local cluster "
                        "(etcds://: TLS, with the --etcd-ca ... options below)")
    p.add_argument("--etcd-tls", default=None, metavar="DIR",
                   help="with --ha and no --etcd: the local cluster serves TLS and wants "
                        "client certificates, from deploy/secure/gen_certs.sh's DIR "
                        "(etcd-ca.pem, etcd.pem; the dispatchers present etcd-client.pem)")
    add_etcd_security_args(p)
    p.set_defaults(func=_run)


START_BROKER = "start"


def add_web_args(p: argparse.ArgumentParser) -> None:
    """`--web [HOST:PORT]` and `--web-allow-submit`, as `up` and `demo` take them."""
    from antfleet.web.server import DEFAULT_LISTEN

    p.add_argument("--web", nargs="?", const=DEFAULT_LISTEN, default=None, metavar="HOST:PORT",
                   help=f"also serve the live dashboard (`antfleet web`; {DEFAULT_LISTEN} "
                   "when no address is given)")
    p.add_argument("--web-allow-submit", action="store_true",
                   help="let the dashboard submit and cancel orders")


def fleet_processes(plan: LaunchPlan, args: argparse.Namespace) -> FleetProcesses:
    """The fleet's children, with the dashboard among them when --web asks for it."""
    if args.web is None:
        return FleetProcesses(plan)
    from antfleet.web.launch import WebFleet

    return WebFleet(plan, args.web, allow_submit=args.web_allow_submit)


def _run(args: argparse.Namespace) -> int:
    if args.robots is not None and args.robots < 1:
        raise SchemaError(f"--robots must be >= 1 (got {args.robots})")
    _check_ha(args)
    cfg = effective_config(args.config, args.robots, args.speed)
    if args.fleet:
        cfg = cfg.model_copy(update={"fleet": check_id(args.fleet, "--fleet")})
    run_dir = Path(args.run_dir or tempfile.mkdtemp(prefix="antfleet-up-"))
    vda_url, vda_start = _vda(args)
    plan = LaunchPlan(
        config=cfg, config_path=write_config(cfg, run_dir), run_dir=run_dir,
        endpoint=args.connect or args.listen or cfg.endpoint,
        embedded_router=args.connect is None,
        record=Path(args.record) if args.record else None, zenoh_config=args.zenoh_config,
        zenoh_config_dir=Path(args.zenoh_config_dir) if args.zenoh_config_dir else None,
        live=args.live, vda5050=vda_url, vda5050_broker=vda_start, ha=args.ha,
        etcd=args.etcd, etcd_args=security_argv(args),
        etcd_tls=Path(args.etcd_tls) if args.etcd_tls else None)
    stop = stop_event(grace_s=None)  # fleet.stop() bounds each child's shutdown itself
    fleet = fleet_processes(plan, args)
    if not plan.embedded_router:
        check_fleet_absent(plan, fleet.zenoh_config_for(watcher_identity(cfg)))
    print(f"antfleet up: {len(cfg.robots)} robots, speed x{cfg.speed:g}, bus {plan.endpoint}, "
          f"logs in {run_dir}", flush=True)
    if vda_url is not None:
        print(f"antfleet up: VDA 5050 agents on {vda_url}"
              + (f" ({vda_start}, started here)" if vda_start else ""), flush=True)
    fleet.start()
    died: list[str] = []
    try:
        died = _watch(fleet, plan, stop, quiet=args.quiet, keep_going=args.keep_going)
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


def _check_ha(args: argparse.Namespace) -> None:
    """--ha and its etcd options, refused before anything starts."""
    if args.ha < 0:
        raise SchemaError(f"--ha must be >= 1 dispatchers (got {args.ha})")
    etcd_opts = (["--etcd"] if args.etcd else []) + (["--etcd-tls"] if args.etcd_tls else [])
    if not args.ha and (etcd_opts or given(args)):
        raise SchemaError(f"{', '.join(etcd_opts + given(args))}: options of --ha N; give "
                          "--ha too")
    if args.etcd is None:
        if given(args):
            raise SchemaError(f"{', '.join(given(args))}: for the cluster --etcd names (up's "
                              "own cluster takes its certificates from --etcd-tls DIR)")
        if args.etcd_tls is not None:
            _check_certs_dir(Path(args.etcd_tls))
        return
    from dispatcher.etcd_client import EtcdError, parse_etcd_url

    if args.etcd_tls is not None:
        raise SchemaError("--etcd-tls makes up's own cluster serve TLS; for the cluster --etcd "
                          "names give --etcd-ca, --etcd-cert and --etcd-key")
    try:
        etcd_security(args, parse_etcd_url(args.etcd).tls)
    except EtcdError as exc:
        raise SchemaError(str(exc).replace("--journal", "--etcd")) from None


ETCD_TLS_FILES = ("etcd-ca.pem", "etcd.pem", "etcd.key", "etcd-client.pem", "etcd-client.key")


def _check_certs_dir(certs: Path) -> None:
    missing = [n for n in ETCD_TLS_FILES if not (certs / n).is_file()]
    if missing:
        raise SchemaError(f"--etcd-tls {certs}: no {', '.join(missing)} (make them with "
                          f"deploy/secure/gen_certs.sh {certs})")


def _vda(args: argparse.Namespace) -> tuple[str | None, str | None]:
    """(broker URL, the broker up starts on it or None) from `--vda5050 [URL]`."""
    if args.vda5050 is None:
        return None, None
    if args.vda5050 == START_BROKER:
        from antfleet.launcher import free_tcp_endpoint, pick_broker

        kind = pick_broker(args.vda5050_broker)
        port = free_tcp_endpoint().rpartition(":")[2]
        return f"mqtt://127.0.0.1:{port}", kind
    from vda5050_bridge.mqtt import parse_broker

    return str(parse_broker(args.vda5050)), None


def check_fleet_absent(plan: LaunchPlan, zenoh_config: str | None) -> None:
    """Joining a router: refuse when this fleet's dispatcher or one of its robots is alive.

    Two dispatchers, or two agents of one name, on one fleet fight over the same plans."""
    keys = FleetKeys(plan.config.fleet)
    settings = SessionSettings(connect=(plan.endpoint,), config_file=zenoh_config,
                               connect_timeout_s=CONNECT_TIMEOUT_S)
    with FleetClient(settings, plan.config.fleet) as client:
        alive = client.alive_tokens(keys.liveliness_all(), timeout=LIVELINESS_QUERY_S)
    ours = {keys.dispatcher_alive()} | {keys.robot_alive(r.robot_id) for r in plan.config.robots}
    taken = [k.rsplit("/", 2)[-2] if "/robots/" in k else "dispatcher"
             for k in sorted(ours & alive)]
    if taken:
        raise LaunchError(
            f"fleet {plan.config.fleet!r} already runs behind {plan.endpoint} "
            f"({', '.join(taken)} alive): stop it first, or start this one under another --fleet")


def watcher_identity(cfg: FleetConfig) -> str:
    """The identity `up` watches the fleet as: a client's (it only reads), the first one."""
    return client_identity(cfg.client_ids()[0])


def _offer(box: queue.Queue[bytes], item: bytes) -> None:
    """Enqueue from a zenoh callback without ever blocking it (drop when the view lags)."""
    try:
        box.put_nowait(item)
    except queue.Full:
        pass


def _watch(fleet: FleetProcesses, plan: LaunchPlan, stop: threading.Event,
           quiet: bool, keep_going: bool) -> list[str]:
    """Wait for readiness, then show the live status until Ctrl-C or a service dies.

    Returns the names of the children that died."""
    box: queue.Queue[bytes] = queue.Queue(maxsize=16)
    reported: set[str] = set()
    who = watcher_identity(plan.config)
    conf = fleet.zenoh_config_for(who)
    settings = SessionSettings(connect=(plan.endpoint,), config_file=conf)
    try:
        session = open_session(settings)
    except Exception as exc:  # noqa: BLE001 - zenoh.ZError is zenoh's own
        raise LaunchError(f"cannot watch the fleet at {plan.endpoint} as {who!r} "
                          f"({conf or 'no Zenoh config'}): {str(exc).split(' at ')[0]}") from None
    with session:
        sub = session.declare_subscriber(
            FleetKeys(plan.config.fleet).fleet_status(),
            lambda s: _offer(box, s.payload.to_bytes()))
        try:
            took = wait_fleet_ready(fleet, _probe(box, stop), len(plan.config.robots),
                                    lambda m: print(m, flush=True), "antfleet up")
        except Stopped:
            return []
        print(f"antfleet up: fleet ready in {took:.0f} s; Ctrl-C stops it", flush=True)
        from antfleet.web.launch import WebFleet

        if isinstance(fleet, WebFleet):
            print(f"antfleet up: dashboard at {fleet.url()}", flush=True)
        if plan.live is not None:
            print(f"antfleet up: Foxglove live view at {live_url(fleet)}", flush=True)
        _live(fleet, box, stop, quiet, keep_going, reported)
        sub.undeclare()
    return sorted(reported)


def live_url(fleet: FleetProcesses, timeout: float = 30.0) -> str:
    """The ws:// URL the live child printed (its log), or where it was asked to listen."""
    child = fleet.child("live")
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and child.running:
        text = child.log_path.read_text(errors="replace") if child.log_path.exists() else ""
        if m := re.search(r"antfleet live: fleet .* at (ws://\S+)", text):
            return m.group(1)
        time.sleep(0.2)
    return f"ws://{fleet.plan.live} (not answering yet; see {child.log_path})"


def _vital(fleet: FleetProcesses, name: str) -> bool:
    """Whether the fleet stops without child `name`: with --ha, the dispatchers stand in
    for one another (the fleet stops when the last one is gone); an etcd member is one of
    three (a majority is enough)."""
    if not fleet.plan.ha:
        return name in SERVICES
    if name.startswith("dispatcher"):
        return not any(c.running for c in fleet.children if c.name.startswith("dispatcher"))
    return name in SERVICES and name != "dispatcher"


def _probe(box: queue.Queue[bytes], stop: threading.Event) -> Callable[[float], FleetStatus | None]:
    def probe(timeout: float) -> FleetStatus | None:
        if stop.is_set():
            raise Stopped()
        try:
            return FleetStatus.from_bytes(box.get(timeout=timeout))
        except (queue.Empty, SchemaError):
            return None

    return probe


def _live(fleet: FleetProcesses, box: queue.Queue[bytes], stop: threading.Event, quiet: bool,
          keep_going: bool, reported: set[str]) -> None:
    tty = sys.stdout.isatty()
    last_print = 0.0
    while not stop.is_set():
        for c in fleet.died():
            if c.name in reported:
                continue
            reported.add(c.name)
            code = c.proc.returncode if c.proc else None
            print(f"antfleet up: child {c.name} died (exit {code}), log {c.log_path}: "
                  f"{last_lines(c.log_path)}", flush=True)
            if _vital(fleet, c.name) and not keep_going:
                print(f"antfleet up: the fleet cannot run without its {c.name}: stopping "
                      "(--keep-going keeps the rest running)", flush=True)
                return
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
