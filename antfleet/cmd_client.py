"""`antfleet submit`, `antfleet status`, `antfleet cancel`: a user's side of the bus."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from antfleet.common_args import add_bus_args, session_settings
from dispatcher.client import ClientError, FleetClient, Refused
from schemas.errors import DecodeError
from schemas.fleet import FleetStatus
from schemas.orders import Order, OrderFile, OrderStatus, TaskSpec, TimeWindow

EXIT_REFUSED = 2


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    s = sub.add_parser("submit", help="submit an order (file or --task) and print the outcome")
    s.add_argument("order_file", nargs="?", help="order JSON (one Order or {\"orders\": [...]})")
    s.add_argument("--task", metavar="STATION", help="one-task order at STATION")
    s.add_argument("--window", nargs=2, type=float, metavar=("EARLIEST", "LATEST"),
                   help="time window in fleet seconds relative to acceptance")
    s.add_argument("--service", type=float, default=0.0, metavar="S", help="service time (s)")
    s.add_argument("--order-id", default=None, help="order id (default: generated)")
    s.add_argument("--wait", action="store_true", help="follow the order to its end")
    s.add_argument("--timeout", type=float, default=600.0, help="--wait limit in wall seconds")
    add_bus_args(s)
    s.set_defaults(func=_submit)

    st = sub.add_parser("status", help="print the fleet status (robots, orders by state)")
    st.add_argument("--json", action="store_true")
    add_bus_args(st)
    st.set_defaults(func=_status)

    c = sub.add_parser("cancel", help="cancel an order that is not done")
    c.add_argument("order_id")
    add_bus_args(c)
    c.set_defaults(func=_cancel)


def orders_from_args(args: argparse.Namespace) -> list[Order]:
    """The orders named on the command line: a file, or one `--task` order."""
    if args.order_file and args.task:
        raise ClientError("give either ORDER_FILE or --task, not both")
    if args.order_file:
        data = json.loads(Path(args.order_file).read_text())
        if isinstance(data, dict) and "orders" in data:
            return list(OrderFile.model_validate(data).orders)
        return [Order.model_validate(data)]
    if not args.task or not args.window:
        raise ClientError("give ORDER_FILE, or --task STATION with --window EARLIEST LATEST")
    oid = args.order_id or f"cli-{int(time.time() * 1000)}"
    task = TaskSpec(task_id="t1", station=args.task,
                    window=TimeWindow(earliest=args.window[0], latest=args.window[1]),
                    service_time=args.service)
    return [Order(order_id=oid, tasks=[task])]


def _client(args: argparse.Namespace) -> FleetClient:
    return FleetClient(session_settings(args), fleet=args.fleet or "default")


def _submit(args: argparse.Namespace) -> int:
    try:
        orders = orders_from_args(args)
    except (ValueError, DecodeError) as exc:  # pydantic's ValidationError is a ValueError
        print(f"antfleet submit: invalid order: {exc}")
        return EXIT_REFUSED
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
            print(f"accepted {ok.order_id}{note}{risk}")
            accepted.append(ok.order_id)
        if watch is not None:
            with watch:
                for oid in accepted:
                    final = watch.final(oid, args.timeout)
                    print(format_outcome(final))
                    refused += final.state != "completed"
    return EXIT_REFUSED if refused else 0


def format_outcome(st: OrderStatus) -> str:
    done = sum(t.state in ("done", "late") for t in st.tasks)
    why = f" ({st.reason})" if st.reason else ""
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
