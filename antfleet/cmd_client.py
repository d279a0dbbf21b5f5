"""`antfleet submit`, `antfleet status`, `antfleet cancel`: a user's side of the bus."""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from antfleet.cli import EXIT_REFUSED, CliError
from antfleet.common_args import add_bus_args, session_settings
from dispatcher.client import (
    CONNECT_TIMEOUT_S,
    FleetClient,
    OrderWatch,
    Refused,
    RobotRefused,
)
from schemas.fleet import FleetStatus
from schemas.keys import DEFAULT_CLIENT, check_id
from schemas.orders import Order, OrderFile, OrderState, OrderStatus, TaskSpec, TimeWindow

CLIENT_ENV = "ANTFLEET_CLIENT"


def add_timeout_arg(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--timeout", type=float, default=CONNECT_TIMEOUT_S, metavar="S",
                        help="wall seconds to find a router and to get each reply (exit 3)")


def add_client_arg(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--client", default=os.environ.get(CLIENT_ENV, DEFAULT_CLIENT),
                        metavar="ID", help=f"who asks (${CLIENT_ENV}, default "
                        f"{DEFAULT_CLIENT!r}): orders belong to the client that submitted "
                        "them; with the secure deployment, the id its certificate is for")


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    s = sub.add_parser("submit", help="submit an order (file or --task) and print the outcome")
    s.add_argument("order_file", nargs="?", help="order JSON (one Order or {\"orders\": [...]})")
    s.add_argument("--task", metavar="STATION", help="one-task order at STATION")
    s.add_argument("--window", nargs=2, type=float, metavar=("EARLIEST", "LATEST"),
                   help="time window in fleet seconds relative to acceptance")
    s.add_argument("--service", type=float, default=0.0, metavar="S", help="service time (s)")
    s.add_argument("--order-id", default=None, help="order id (default: generated)")
    s.add_argument("--wait", action="store_true",
                   help="follow the order to its end, printing its progress")
    s.add_argument("--wait-timeout", type=float, default=600.0, metavar="S",
                   help="give up --wait after S wall seconds (exit 3)")
    add_timeout_arg(s)
    add_client_arg(s)
    add_bus_args(s)
    s.set_defaults(func=_submit)

    st = sub.add_parser("status", help="print the fleet status (robots, orders by state)")
    st.add_argument("--json", action="store_true", help="print the status as JSON")
    add_timeout_arg(st)
    add_bus_args(st)
    st.set_defaults(func=_status)

    c = sub.add_parser("cancel", help="cancel an order that is not done")
    c.add_argument("order_id")
    add_timeout_arg(c)
    add_client_arg(c)
    add_bus_args(c)
    c.set_defaults(func=_cancel)

    for name, paused, text in (
            ("pause", True, "stop a robot where it is and hold it there until resumed"),
            ("resume", False, "let a paused robot go on with its plan")):
        p = sub.add_parser(name, help=text)
        p.add_argument("robot_id", metavar="ROBOT")
        add_timeout_arg(p)
        add_bus_args(p)
        p.set_defaults(func=_pause, paused=paused)


def orders_from_args(args: argparse.Namespace) -> list[Order]:
    """The orders named on the command line: a file, or one `--task` order."""
    if args.order_file and args.task:
        raise CliError("give either ORDER_FILE or --task, not both")
    if args.order_file:
        try:
            data = json.loads(Path(args.order_file).read_text())
        except json.JSONDecodeError as exc:
            raise CliError(f"{args.order_file}: not valid JSON: {exc}") from None
        if isinstance(data, dict) and "orders" in data:
            return list(OrderFile.model_validate(data).orders)
        return [Order.model_validate(data)]
    if not args.task or not args.window:
        raise CliError("give ORDER_FILE, or --task STATION with --window EARLIEST LATEST")
    oid = args.order_id or f"cli-{int(time.time() * 1000)}"
    task = TaskSpec(task_id="t1", station=args.task,
                    window=TimeWindow(earliest=args.window[0], latest=args.window[1]),
                    service_time=args.service)
    return [Order(order_id=oid, tasks=[task])]


def _client(args: argparse.Namespace) -> FleetClient:
    return FleetClient(session_settings(args), fleet=args.fleet or "default",
                       timeout=args.timeout, connect_timeout=args.timeout,
                       client_id=check_id(getattr(args, "client", DEFAULT_CLIENT), "--client"))


def _submit(args: argparse.Namespace) -> int:
    orders = orders_from_args(args)  # a bad file or field: one line each, exit 1 (cli.main)
    refused = 0
    with _client(args) as client:
        watch = client.watch() if args.wait else None
        accepted: list[str] = []
        for order in orders:
            try:
                ok = client.submit(order)
            except Refused as exc:
                print(f"rejected {order.order_id}: {exc.rejection.code}: {exc.rejection.message}")
                refused += 1
                continue
            note = " (duplicate, already accepted)" if ok.duplicate else ""
            risk = f" at risk: {', '.join(ok.at_risk)}" if ok.at_risk else ""
            print(f"accepted {ok.order_id}{note}{risk}", flush=True)
            accepted.append(ok.order_id)
        if watch is not None:
            with watch:
                for oid in accepted:
                    final = follow(watch, oid, args.wait_timeout)
                    print(format_outcome(final), flush=True)
                    refused += final.state != "completed"
    return EXIT_REFUSED if refused else 0


def follow(watch: OrderWatch, order_id: str, timeout: float) -> OrderStatus:
    """Print each change of an order's progress until it is final; returns the final status."""
    last = ""
    for st in watch.progress(order_id, timeout):
        line = format_progress(st)
        if line != last and not st.state.final:
            print(line, flush=True)
            last = line
        if st.state.final:
            return st
    raise AssertionError("unreachable: progress() ends with a final status or raises")


def format_progress(st: OrderStatus) -> str:
    """`o-17: planned; t1 -> r3 (eta 12.3 s after acceptance)`, times as submitted."""
    base = st.accepted_at or 0.0
    parts = []
    for t in st.tasks:
        where = f" -> {t.robot_id}" if t.robot_id else ""
        if t.state in ("done", "late") and t.done_at is not None:
            when = f" at {t.done_at - base:.1f} s"
        elif t.state in ("arrived", "in_service") and t.arrived_at is not None:
            when = f" since {t.arrived_at - base:.1f} s"
        elif t.eta is not None:
            when = f" (eta {t.eta - base:.1f} s, due by {t.window.latest - base:.1f} s)"
        else:
            when = ""
        parts.append(f"{t.task_id} {t.state}{where}{when}")
    return f"{st.order_id}: {st.state}; " + ", ".join(parts)


def format_outcome(st: OrderStatus) -> str:
    done = sum(t.state in ("done", "late") for t in st.tasks)
    why = f" ({st.code}: {st.reason})" if st.code and st.reason else (
        f" ({st.reason})" if st.reason else "")
    return f"{st.order_id}: {st.state}{why}, {done}/{len(st.tasks)} tasks done"


def _status(args: argparse.Namespace) -> int:
    with _client(args) as client:
        st = client.fleet_status()
    if args.json:
        print(st.model_dump_json(indent=2))
    else:
        print(format_fleet_status(st))
    return 0


def format_fleet_status(st: FleetStatus) -> str:
    lines = [f"fleet {st.fleet}  t={st.stamp:.1f}s  speed x{st.clock.speed:g}"]
    for r in st.robots:
        alive = "up  " if r.alive else "LOST"
        lines.append(f"  {r.robot_id:<10} {alive} {r.mode or '-':<8} task={r.task_id or '-'}")
    orders = ", ".join(f"{k}={v}" for k, v in sorted(st.orders_by_state.items())) or "none"
    lines.append(f"  orders: {orders}")
    for o in st.open_orders:
        robots = ",".join(o.robots) or "-"
        eta = f"eta in {o.eta - st.stamp:.1f} s" if o.eta is not None else "not planned yet"
        late = "  LATE" if (o.eta or st.stamp) > o.due else ""
        lines.append(f"    {o.order_id:<16} {o.state.value:<11} {robots:<8} {eta}, "
                     f"due in {o.due - st.stamp:.1f} s{late}")
    shown, total = len(st.open_orders), sum(
        v for k, v in st.orders_by_state.items() if not OrderState(k).final)
    if total > shown:
        lines.append(f"    ... and {total - shown} more open orders")
    return "\n".join(lines)


def _cancel(args: argparse.Namespace) -> int:
    with _client(args) as client:
        try:
            ok = client.cancel(args.order_id)
        except Refused as exc:
            print(f"not cancelled {args.order_id}: {exc.rejection.code}: {exc.rejection.message}")
            return EXIT_REFUSED
    print(f"cancelled {ok.order_id} (state {ok.state})")
    return 0


def _pause(args: argparse.Namespace) -> int:
    """Ask the robot itself (agent or bridge) to pause or resume; it answers its state."""
    rid = check_id(args.robot_id, "ROBOT")
    with _client(args) as client:
        try:
            reply = client.pause(rid, args.paused)
        except RobotRefused as exc:
            print(f"not {'paused' if args.paused else 'resumed'}: {exc}")
            return EXIT_REFUSED
    note = f" ({reply.note})" if reply.note else ""
    print(f"{rid}: {'paused' if reply.paused else 'running'}{note}")
    return 0
