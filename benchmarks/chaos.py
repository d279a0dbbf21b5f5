"""Chaos runs: orders stream into a real fleet while its router, an agent and the dispatcher
are killed, frozen and restarted at seeded random times. Counts what a warehouse would.

Each run starts a router, the dispatcher (with its journal), the recorder and three
agents at x10 through `antfleet.launcher`, then, while orders stream in:
- the router is SIGKILLed and restarted on its port 3 times (down 1-2.5 s each);
- one agent is SIGSTOPped for 4 s (past its 2 s liveliness lease) and resumed;
- the dispatcher is SIGKILLed once and restarted on its journal.
A client submits with retries (a lost reply is retried; a duplicate is idempotent)
and follows every accepted order to its end.

Per run: orders accepted, completed, done twice (a task served twice by the robots,
from the agents' own logs, which survive any bus outage; re-reports of a task already
done are not services), stuck (accepted, never final), and the frozen robot's
reassignment delay (fleet s from its token's drop to another robot's plan carrying
its task, from the MCAP).

    python -m benchmarks.chaos [--runs 10] [--seed 1] [--orders 24]
"""

from __future__ import annotations

import argparse
import os
import random
import re
import signal
import time
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from antfleet.demo import status_probe
from antfleet.fleetconf import effective_config, write_config
from antfleet.launcher import FleetProcesses, LaunchPlan, free_tcp_endpoint
from antfleet.readiness import wait_fleet_ready
from dispatcher.client import ClientError, FleetClient, Refused
from schemas.orders import Order, OrderStatus, TaskSpec, TimeWindow
from schemas.transport import SessionSettings

SPEED = 10.0
ROBOTS = 3
FREEZE_S = 4.0
_DONE = re.compile(r"agent (\S+): t=\S+ task_done task=(\S+)(?P<rest>.*)")


@dataclass(frozen=True)
class Fault:
    at: float  # wall s after the stream starts
    kind: str  # router | freeze | dispatcher
    down_s: float
    target: str = ""


@dataclass
class ChaosResult:
    seed: int
    orders: int = 0
    accepted: int = 0
    completed: int = 0
    other_final: int = 0
    stuck: int = 0
    done_twice: int = 0  # from the agents' logs
    done_twice_in_log: int = 0  # from the MCAP's task_done events
    frozen: str = ""
    reassign_delay_s: float | None = None  # fleet s; None when the frozen robot held nothing
    faults: list[str] = field(default_factory=list)
    wall_s: float = 0.0


def schedule(seed: int, span_s: float) -> list[Fault]:
    """Three router restarts, one 4 s freeze, one dispatcher kill, in a seeded order at
    seeded times, one per fifth of the stream (so each fault's effect can be told apart).
    The robot frozen is the one a probe order was just planned on."""
    rng = random.Random(seed)
    kinds = ["router", "router", "router", "freeze", "dispatcher"]
    rng.shuffle(kinds)
    slot = span_s / len(kinds)
    out = []
    for i, kind in enumerate(kinds):
        at = (i + rng.uniform(0.1, 0.4)) * slot
        if kind == "router":
            out.append(Fault(at, kind, rng.uniform(1.0, 2.5)))
        elif kind == "freeze":
            out.append(Fault(at, kind, FREEZE_S, f"r{rng.randint(1, ROBOTS)}"))
        else:
            out.append(Fault(at, kind, rng.uniform(0.5, 1.5)))
    return out


def orders(seed: int, n: int, stations: list[str]) -> list[Order]:
    """One- and two-task orders with wide windows: the run tests exactly-once, not speed."""
    rng = random.Random(seed + 1000)
    out = []
    for i in range(n):
        oid = f"c{seed}-{i:02d}"
        tasks = [TaskSpec(task_id=f"{oid}-t{k}", station=rng.choice(stations),
                          window=TimeWindow(earliest=0.0, latest=2000.0), service_time=1.0)
                 for k in range(1 if rng.random() < 0.7 else 2)]
        out.append(Order(order_id=oid, tasks=tasks))
    return out


def _submit(cli: FleetClient, order: Order, deadline: float) -> bool:
    """Until accepted (True) or refused (False); outages in between are retried."""
    while time.monotonic() < deadline:
        try:
            cli.submit(order)
            return True
        except Refused:
            return False
        except ClientError:
            time.sleep(0.3)
    return False


def _probe_holder(cli: FleetClient, stations: list[str], tag: str,
                  accepted: list[str]) -> str | None:
    """Submit a two-task order and return the robot it is planned on, once it is.

    The freeze then has something to move, whatever the rest of the stream left open."""
    far = [stations[0], stations[-1]]
    probe = Order(order_id=f"probe-{tag}", tasks=[
        TaskSpec(task_id=f"probe-{tag}-t{k}", station=st,
                 window=TimeWindow(earliest=0.0, latest=2000.0), service_time=1.0)
        for k, st in enumerate(far)])
    if not _submit(cli, probe, time.monotonic() + 30.0):
        return None
    accepted.append(probe.order_id)
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        try:
            st = cli.order_status(probe.order_id, timeout=2.0)
        except ClientError:
            continue
        held = [t.robot_id for t in st.tasks if t.robot_id and not t.state.final]
        if held:
            return held[0]
        time.sleep(0.05)
    return None


def _apply(fleet: FleetProcesses, cli: FleetClient, f: Fault, log: dict[str, Any],
           stations: list[str], accepted: list[str]) -> None:
    if f.kind == "freeze":
        target = _probe_holder(cli, stations, str(len(log)), accepted) or f.target
        log["freeze"], log["frozen"] = time.time(), target
        proc = fleet.child(target).proc
        assert proc is not None
        os.kill(proc.pid, signal.SIGSTOP)
        time.sleep(f.down_s)
        os.kill(proc.pid, signal.SIGCONT)
        return
    log[f"{f.kind}{len(log)}"] = time.time()
    fleet.kill(f.kind)
    time.sleep(f.down_s)
    fleet.restart(f.kind)


def run(seed: int, out: Path, n_orders: int = 24, span_s: float = 40.0,
        say: Any = print) -> ChaosResult:
    """One chaos run; everything it starts is stopped before it returns."""
    res = ChaosResult(seed, orders=n_orders + 1)  # the stream and the freeze's probe
    t0 = time.monotonic()
    cfg = effective_config(None, ROBOTS, SPEED)
    run_dir = out / f"seed{seed}"
    mcap = run_dir / "chaos.mcap"
    plan = LaunchPlan(config=cfg, config_path=write_config(cfg, run_dir), run_dir=run_dir,
                      endpoint=free_tcp_endpoint(), embedded_router=True, record=mcap)
    for suffix in ("", "-wal", "-shm"):
        Path(f"{run_dir / 'journal.db'}{suffix}").unlink(missing_ok=True)
    mcap.unlink(missing_ok=True)
    fleet = FleetProcesses(plan)
    fleet.start()
    accepted: list[str] = []
    applied: dict[str, Any] = {}  # fault -> unix time it began; "frozen": which robot
    try:
        with FleetClient(SessionSettings(connect=(plan.endpoint,)), cfg.fleet,
                         timeout=3.0) as cli:
            wait_fleet_ready(fleet, status_probe(cli), ROBOTS, lambda m: None, "chaos")
            stations = sorted(s.name for s in cli.fleet_map().stations
                              if not s.name.startswith("dock"))
            todo = orders(seed, n_orders, stations)
            faults = schedule(seed, span_s)
            res.faults = [f"{f.kind}{'(' + f.target + ')' if f.target else ''}@{f.at:.1f}s"
                          for f in faults]
            start = time.monotonic()
            gap = span_s / max(n_orders, 1)
            for i, order in enumerate(todo):
                while faults and faults[0].at <= time.monotonic() - start:
                    _apply(fleet, cli, faults.pop(0), applied, stations, accepted)
                if _submit(cli, order, time.monotonic() + 60.0):
                    accepted.append(order.order_id)
                time.sleep(max(0.0, start + (i + 1) * gap - time.monotonic()))
            for f in faults:
                _apply(fleet, cli, f, applied, stations, accepted)
            finals = _follow(cli, accepted, deadline=time.monotonic() + 240.0)
    finally:
        fleet.stop()
    res.accepted = len(accepted)
    res.completed = sum(1 for s in finals.values() if s.state == "completed")
    res.other_final = sum(1 for s in finals.values() if s.state.final) - res.completed
    res.stuck = res.accepted - res.completed - res.other_final
    services = services_in_logs(run_dir)
    res.done_twice = sum(1 for n in services.values() if n > 1)
    res.done_twice_in_log = sum(1 for n in services_in_mcap(mcap).values() if n > 1)
    if "freeze" in applied:
        res.frozen = applied["frozen"]
        res.reassign_delay_s = reassign_delay(mcap, res.frozen, applied["freeze"])
    res.wall_s = time.monotonic() - t0
    say(f"chaos seed {seed}: {res.accepted}/{res.orders} accepted, {res.completed} completed, "
        f"{res.done_twice} done twice, {res.stuck} stuck ({res.wall_s:.0f} s)")
    return res


def _follow(cli: FleetClient, ids: list[str], deadline: float) -> dict[str, OrderStatus]:
    """Each order's last status, asked for until all are final or the deadline passes."""
    last: dict[str, OrderStatus] = {}
    while time.monotonic() < deadline:
        for oid in ids:
            if oid in last and last[oid].state.final:
                continue
            try:
                last[oid] = cli.order_status(oid, timeout=2.0)
            except ClientError:
                pass
        if all(oid in last and last[oid].state.final for oid in ids):
            break
        time.sleep(1.0)
    return last


def services_in_logs(run_dir: Path) -> Counter[str]:
    """task_done lines in the agents' own logs, by task id; 'already done' re-reports of a
    task the robot had finished are not a second service."""
    out: Counter[str] = Counter()
    for p in run_dir.glob("agent-*.log"):
        for m in _DONE.finditer(p.read_text(errors="replace")):
            if "already done" not in m.group("rest"):
                out[m.group(2)] += 1
    return out


def services_in_mcap(mcap: Path) -> Counter[tuple[str, str]]:
    """task_done events the recorder got, by (order, task); outages hide some, never add."""
    from fleetlog.reader import RunReader
    from schemas.robot import EventKind, RobotEvent

    out: Counter[tuple[str, str]] = Counter()
    with RunReader(mcap) as r:
        for _, ev in r.messages("antfleet/*/robots/*/events", model=RobotEvent):
            if ev.kind == EventKind.TASK_DONE and ev.reason != "already done" and ev.task_id:
                out[(ev.order_id or "", ev.task_id)] += 1
    return out


def reassign_delay(mcap: Path, robot: str, after: float) -> float | None:
    """Fleet s from `robot`'s first token drop after unix time `after` to another robot's
    plan carrying one of the tasks its last plan before the drop held."""
    from fleetlog.reader import RunReader
    from schemas.robot import Plan

    held: set[tuple[str, str]] = set()
    dropped: float | None = None
    with RunReader(mcap) as r:
        for e in r.entries(["antfleet/*/robots/*/plan", f"antfleet/*/robots/{robot}/alive"]):
            t = e.log_time / 1e9
            if e.topic.endswith("/alive"):
                if dropped is None and t >= after and \
                        b'"alive":false' in e.data.replace(b" ", b""):
                    dropped = t
                continue
            try:
                plan = Plan.from_bytes(e.data)
            except Exception:  # noqa: BLE001 - a raw payload: not a plan
                continue
            keys = {(pt.order_id, pt.task_id) for pt in plan.tasks}
            if plan.robot_id == robot and dropped is None:
                held = keys
            elif dropped is not None and plan.robot_id != robot and keys & held:
                return (t - dropped) * SPEED
    return None


def main(argv: list[str] | None = None) -> int:
    from benchmarks.common import OUT_DIR, print_table, write_json

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--orders", type=int, default=24)
    args = ap.parse_args(argv)
    out = OUT_DIR / "chaos"
    rows = [asdict(run(args.seed + i, out, args.orders)) for i in range(args.runs)]
    cols = ["seed", "orders", "accepted", "completed", "other_final", "stuck", "done_twice",
            "done_twice_in_log", "frozen", "reassign_delay_s", "wall_s"]
    ok = all(r["done_twice"] == r["done_twice_in_log"] == r["stuck"] == 0
             and r["completed"] == r["accepted"] for r in rows)
    delays = [r["reassign_delay_s"] for r in rows if r["reassign_delay_s"] is not None]
    for r in rows:
        d = r["reassign_delay_s"]
        r["reassign_delay_wall_s"] = None if d is None else d / SPEED
    cols.insert(cols.index("reassign_delay_s") + 1, "reassign_delay_wall_s")
    summary = {"speed": SPEED, "runs": rows, "targets": {
        "every accepted order completed, none twice, none stuck": "PASS" if ok else "MISS",
        "reassigned within 3 fleet s": "PASS" if delays and max(delays) <= 3.0 else "MISS"}}
    print_table(rows, cols)
    print(summary["targets"])
    write_json("chaos", summary)
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
