"""Dense traffic: the demo with 8 robots and 60 orders at x10, optionally under busy loops.
Counts what a warehouse would notice: robots blocked for long, deadlocks, orders served.

Each run is `antfleet.demo.run_demo` (router, dispatcher, recorder, agents, a seeded
order stream) and reads its MCAP back: per robot, the longest stretch of consecutive
states in mode `blocked` (fleet s); the last fleet status's deadlock counters; the
orders that ended completed. Issue 16's target: no robot blocked longer than 30
fleet s in 100 seeded runs under two busy loops (`--busy 2`).

    python -m benchmarks.dense [--runs 100] [--seed 1] [--busy 2]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

BLOCKED_TARGET_S = 30.0
ROBOTS = 8
ORDERS = 60
SPEED = 10.0


@dataclass
class DenseResult:
    seed: int
    orders: int = 0
    completed: int = 0
    late: int = 0
    failed: int = 0
    unfinished: int = 0
    longest_blocked_s: float = 0.0
    longest_blocked_robot: str = ""
    deadlocks_resolved: int = 0
    deadlocks_unresolved: int = 0
    wall_s: float = 0.0


def blocked_stretches(mcap: Path) -> dict[str, float]:
    """Per robot, the longest run of consecutive `blocked` states, in fleet seconds."""
    from fleetlog.reader import RunReader
    from schemas.robot import RobotMode, RobotState

    since: dict[str, float] = {}
    longest: dict[str, float] = {}
    with RunReader(mcap) as r:
        for _, st in r.messages("robots/*/state", model=RobotState):
            rid = st.robot_id
            if st.mode == RobotMode.BLOCKED:
                start = since.setdefault(rid, st.stamp)
                longest[rid] = max(longest.get(rid, 0.0), st.stamp - start)
            else:
                since.pop(rid, None)
    return longest


def deadlock_counts(mcap: Path) -> tuple[int, int]:
    """The last fleet status's (resolved, unresolved) deadlock counters."""
    from fleetlog.reader import RunReader
    from schemas.fleet import FleetStatus

    last = (0, 0)
    with RunReader(mcap) as r:
        for _, fs in r.messages("fleet/status", model=FleetStatus):
            last = (fs.deadlocks_resolved, fs.deadlocks_unresolved)
    return last


def run(seed: int, out: Path) -> DenseResult:
    from antfleet.demo import run_demo

    t0 = time.monotonic()
    res = DenseResult(seed)
    outcome = run_demo(out / f"seed{seed}", robots=ROBOTS, speed=SPEED, n_orders=ORDERS,
                       seed=seed, timeout_s=120.0, log=lambda m: None)
    res.orders = len(outcome.final_states)
    res.completed = sum(1 for s in outcome.final_states.values() if s == "completed")
    res.late = sum(1 for s in outcome.final_states.values() if s == "late")
    res.failed = sum(1 for s in outcome.final_states.values() if s == "failed")
    res.unfinished = sum(1 for s in outcome.final_states.values() if s == "unfinished")
    stretches = blocked_stretches(outcome.mcap)
    if stretches:
        res.longest_blocked_robot, res.longest_blocked_s = max(stretches.items(),
                                                               key=lambda kv: kv[1])
    res.deadlocks_resolved, res.deadlocks_unresolved = deadlock_counts(outcome.mcap)
    res.wall_s = time.monotonic() - t0
    return res


def _spin(parent: int) -> None:
    """Burn a core until the benchmark ends, or dies: a killed benchmark's daemon
    processes are not reaped, so each checks that its parent is still there."""
    while os.getppid() == parent:
        for _ in range(1_000_000):
            pass


def main(argv: list[str] | None = None) -> int:
    from benchmarks.common import OUT_DIR, print_table, write_json

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--busy", type=int, default=2, help="busy-loop processes meanwhile")
    args = ap.parse_args(argv)
    ctx = mp.get_context("spawn")
    busy = [ctx.Process(target=_spin, args=(os.getpid(),), daemon=True)
            for _ in range(args.busy)]
    for p in busy:
        p.start()
    rows = []
    try:
        for i in range(args.runs):
            r = run(args.seed + i, OUT_DIR / "dense")
            print(f"dense seed {r.seed}: {r.completed}/{r.orders} completed ({r.late} late, "
                  f"{r.failed} failed, {r.unfinished} unfinished), longest blocked "
                  f"{r.longest_blocked_s:.1f} fleet s ({r.longest_blocked_robot}), deadlocks "
                  f"{r.deadlocks_resolved} resolved / {r.deadlocks_unresolved} not "
                  f"({r.wall_s:.0f} s)", flush=True)
            rows.append(asdict(r))
    finally:
        for p in busy:
            p.terminate()
    print_table(rows, ["seed", "orders", "completed", "late", "failed", "unfinished",
                       "longest_blocked_s",
                       "longest_blocked_robot", "deadlocks_resolved", "deadlocks_unresolved",
                       "wall_s"])
    worst = max((r["longest_blocked_s"] for r in rows), default=0.0)
    ok = worst <= BLOCKED_TARGET_S and len(rows) >= 100
    verdict = "PASS" if ok else "MISS"
    target = f"no robot blocked > {BLOCKED_TARGET_S:g} fleet s in 100 runs"
    print(f"{target}: {verdict} (worst {worst:.1f} fleet s over {len(rows)} runs, "
          f"{args.busy} busy loops)")
    write_json("dense", {"runs": rows, "busy": args.busy,
                         "targets": {target: verdict}, "worst_blocked_s": worst})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
