"""Dispatcher intake reply latency (p50/p99) and accept-to-plan latency, over a real bus.

Starts an `antfleet router`, an `antfleet dispatcher` (journal on, synchronous=FULL)
and agents on loopback, then from a client session: submits malformed payloads and
good orders one at a time and times each reply (query sent -> reply received), and
for every accepted order the time from its accept reply to the first plan on the
bus that carries one of its tasks. Prints a table, writes bench-out/intake_latency.json.

The machine is shared (2 cores, other work running), so figures are noisy; the
accept-to-plan time is mostly one planning run (a new order starts one at once, or
hurries the one under way, which then has to finish its iteration and reservations).

    .venv/bin/python -m benchmarks.intake_latency [--orders 60] [--malformed 200]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from benchmarks.common import print_table, write_json
from fleetbus import open_session
from schemas.config import AcoConfig, DispatcherConfig, FleetConfig, PlannerConfig, RobotConfig
from schemas.keys import FleetKeys
from schemas.orders import Order, TaskSpec, TimeWindow
from schemas.robot import Plan
from schemas.transport import SessionSettings
from tests.procs import endpoint, free_port, spawn, stop, wait_port

FLEET = "bench"
KEYS = FleetKeys(FLEET)
STATIONS = [f"s{i:02d}" for i in range(1, 17)]


def _pct(xs: list[float], q: float) -> float:
    if not xs:
        return float("nan")
    s = sorted(xs)
    return s[min(len(s) - 1, max(0, round(q * (len(s) - 1))))]


def _row(name: str, xs: list[float]) -> dict[str, Any]:
    ms = [x * 1000 for x in xs]
    return {"measure": name, "n": len(ms), "p50_ms": _pct(ms, 0.5), "p99_ms": _pct(ms, 0.99),
            "max_ms": max(ms) if ms else float("nan"),
            "mean_ms": statistics.fmean(ms) if ms else float("nan")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--orders", type=int, default=60)
    ap.add_argument("--malformed", type=int, default=200)
    ap.add_argument("--robots", type=int, default=3)
    ap.add_argument("--speed", type=float, default=10.0)
    ap.add_argument("--gap", type=float, default=0.15, help="wall seconds between good orders")
    args = ap.parse_args(argv)

    tmp = Path(tempfile.mkdtemp(prefix="intake-bench-"))
    cfg = FleetConfig(
        fleet=FLEET, speed=args.speed,
        robots=[RobotConfig(robot_id=f"r{i + 1}", start=f"dock{i + 1}")
                for i in range(args.robots)],
        planner=PlannerConfig(aco=AcoConfig(time_limit_s=0.1, no_improvement=50)),
        dispatcher=DispatcherConfig(planning_tick_s=0.1))
    cfg_path = tmp / "fleet.json"
    cfg_path.write_text(cfg.model_dump_json())
    port = free_port()
    ep = endpoint(port)
    epoch = repr(time.time())
    procs = [spawn(["router", "--listen", ep], tmp / "router.log")]
    try:
        wait_port(port)
        procs.append(spawn(["dispatcher", "--config", str(cfg_path), "--connect", ep,
                            "--journal", str(tmp / "journal.db"), "--epoch", epoch],
                           tmp / "dispatcher.log"))
        for r in cfg.robots:
            procs.append(spawn(["agent", "--id", r.robot_id, "--config", str(cfg_path),
                                "--connect", ep, "--epoch", epoch], tmp / f"{r.robot_id}.log"))
        rows, raw = _measure(ep, args)
    finally:
        for p in reversed(procs):
            stop(p)
    print_table(rows, ["measure", "n", "p50_ms", "p99_ms", "max_ms", "mean_ms"])
    out = write_json("intake_latency", {"config": vars(args), "rows": rows, "samples_s": raw,
                                        "note": "shared 2-core machine; wall-clock figures"})
    print(f"wrote {out}")
    return 0


def _measure(ep: str, args: argparse.Namespace) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    first_plan: dict[str, float] = {}
    lock = threading.Lock()

    def on_plan(sample: Any) -> None:
        t = time.perf_counter()
        plan = Plan.from_bytes(sample.payload.to_bytes())
        with lock:
            for task in plan.tasks:
                first_plan.setdefault(task.order_id, t)

    with open_session(SessionSettings(connect=(ep,))) as s:
        sub = s.declare_subscriber(KEYS.robot_plan("*"), on_plan)

        def ask(payload: bytes) -> tuple[bool, float]:
            t0 = time.perf_counter()
            for reply in s.get(KEYS.orders_submit(), payload=payload, timeout=10.0):
                return reply.ok is not None, time.perf_counter() - t0
            raise RuntimeError("no reply from the dispatcher")

        # Wait for the dispatcher and every robot (alive on fleet/status).
        deadline = time.monotonic() + 60
        while True:
            try:
                ask(b"warm-up")
                break
            except RuntimeError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        time.sleep(1.0)

        bad = [b"", b"{", b"\xff" * 64, b'{"order_id": 3}', b"[" * 3000]
        malformed = [ask(bad[i % len(bad)])[1] for i in range(args.malformed)]
        accepted_at: dict[str, float] = {}
        good: list[float] = []
        for i in range(args.orders):
            o = Order(order_id=f"b{i}", tasks=[TaskSpec(
                task_id="t0", station=STATIONS[i % len(STATIONS)],
                window=TimeWindow(earliest=0, latest=5000), service_time=1.0)])
            ok, dt = ask(o.to_bytes())
            if ok:
                accepted_at[o.order_id] = time.perf_counter()
                good.append(dt)
            time.sleep(args.gap)
        time.sleep(2.0)
        sub.undeclare()
    with lock:
        a2p = [first_plan[o] - t for o, t in accepted_at.items() if o in first_plan]
    rows = [_row("reply: malformed", malformed), _row("reply: accepted", good),
            _row("accept -> first plan", a2p)]
    rows[-1]["unplanned"] = len(accepted_at) - len(a2p)
    return rows, {"malformed": malformed, "accepted": good, "accept_to_plan": a2p}


if __name__ == "__main__":
    raise SystemExit(main())
