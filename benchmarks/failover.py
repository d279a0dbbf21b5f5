"""Takeovers of a hot-standby fleet: the leader SIGKILLed 10 times while orders stream in.

A fleet as `antfleet up --ha 2` starts it (a 3-member etcd cluster on loopback, the
router, two dispatchers on the etcd journal, two agents at x10). Each round submits
two orders, waits until a task is done (the fleet is mid-run), SIGKILLs whichever
dispatcher leads, and measures the takeover: wall seconds from the kill to the first
plan of the new epoch on the bus (the new leader republishes every robot's plan at
once). The killed dispatcher is restarted as the standby for the next round. At the
end every accepted order must be completed (lost: accepted and not completed) and no
task done twice (in the journal read back from etcd, and in the agents' own logs).

    python -m benchmarks.failover [--takeovers 10] [--seed 1] [--tls]

`--tls` runs the cluster over TLS with client certificates (`up --ha --etcd-tls`, the
certificates from deploy/secure/gen_certs.sh), as the multi-host recipe does.

Writes bench-out/failover.json (failover-tls.json with --tls); the processes' logs stay in
bench-out/failover-run/.
"""

from __future__ import annotations

import argparse
import random
import shutil
import signal
import statistics
import time
from pathlib import Path
from typing import Any

from benchmarks.chaos import services_in_logs
from dispatcher.leader import LEASE_TTL_S
from schemas.orders import OrderState
from schemas.robot import EventKind
from tests.ha.fleet import HaFleet, ha_fleet
from tests.procs import wait_for

STATIONS = [f"s{i:02d}" for i in range(1, 17)]
TARGET_S = LEASE_TTL_S + 1.0
WAIT_S = 120.0  # failure timeouts only


def _takeover(f: HaFleet, rnd: random.Random, k: int) -> dict[str, Any]:
    seen = len(f.watch.events_of(EventKind.TASK_DONE))
    for _ in range(2):
        f.submit(rnd.choice(STATIONS))
    wait_for(lambda: len(f.watch.events_of(EventKind.TASK_DONE)) > seen, WAIT_S, "a task done")
    leader, epoch = f.leader_child()
    t_kill = time.monotonic()
    f.fleet.kill(leader.name, signal.SIGKILL)

    def first_new() -> float | None:
        with f.watch.lock:
            return next((t for t, p in f.watch.plans if t >= t_kill and p.epoch > epoch), None)

    wait_for(lambda: first_new() is not None, WAIT_S, "a plan of the new epoch")
    took = (first_new() or t_kill) - t_kill
    new, new_epoch = f.leader_child()
    print(f"takeover {k + 1}: {leader.name} killed at epoch {epoch}, {new.name} leads at "
          f"epoch {new_epoch} after {took:.2f} s", flush=True)
    f.restart(leader)
    return {"takeover": k + 1, "killed": leader.name, "old_epoch": epoch,
            "new_leader": new.name, "new_epoch": new_epoch, "takeover_s": took}


def run(n: int, seed: int, tmp: Path, tls: bool = False) -> dict[str, Any]:
    rnd = random.Random(seed)
    certs = None
    if tls:
        from tests.e2e.secure import gen_certs

        certs = gen_certs(tmp / "certs")
    with ha_fleet(tmp, None, etcd_tls=certs) as f:
        rows = [_takeover(f, rnd, k) for k in range(n)]
        wait_for(lambda: f.watch.final(f.accepted), WAIT_S * 2, "every order final")
        states = {o: s.state for o in f.accepted if (s := f.watch.last(o)) is not None}
        counts = f.done_counts()
        served = services_in_logs(f.run_dir)
    lost = sorted(o for o in f.accepted if states.get(o) != OrderState.COMPLETED)
    twice = sorted({f"{o}/{t}" for (o, t), c in counts.items() if c > 1}
                   | {t for t, c in served.items() if c > 1})
    xs = sorted(r["takeover_s"] for r in rows)
    return {"ttl_s": LEASE_TTL_S, "target_s": TARGET_S, "tls": tls, "takeovers": rows,
            "takeover_p50_s": statistics.median(xs), "takeover_max_s": xs[-1],
            "orders_accepted": len(f.accepted), "orders_lost": lost, "done_twice": twice}


def main(argv: list[str] | None = None) -> int:
    from benchmarks.common import print_table, write_json

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--takeovers", type=int, default=10)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--tls", action="store_true",
                    help="the etcd cluster over TLS with client certificates")
    args = ap.parse_args(argv)
    from benchmarks.common import OUT_DIR

    run_dir = OUT_DIR / "failover-run"  # the processes' logs, kept for a look afterwards
    shutil.rmtree(run_dir, ignore_errors=True)
    run_dir.mkdir(parents=True)
    res = run(args.takeovers, args.seed, run_dir, args.tls)
    print_table(res["takeovers"], ["takeover", "killed", "old_epoch", "new_leader",
                                   "new_epoch", "takeover_s"])
    res["targets"] = {
        f"takeover p50 <= TTL + 1 s ({TARGET_S:g} s)":
            "PASS" if res["takeover_p50_s"] <= TARGET_S else "MISS",
        f"takeover max <= TTL + 1 s ({TARGET_S:g} s)":
            "PASS" if res["takeover_max_s"] <= TARGET_S else "MISS",
        "orders lost: 0": "PASS" if not res["orders_lost"] else "MISS",
        "tasks done twice: 0": "PASS" if not res["done_twice"] else "MISS"}
    print(f"takeover p50 {res['takeover_p50_s']:.2f} s, max {res['takeover_max_s']:.2f} s; "
          f"orders accepted {res['orders_accepted']}, lost {len(res['orders_lost'])}, "
          f"done twice {len(res['done_twice'])}")
    for name, verdict in res["targets"].items():
        print(f"{verdict}  {name}")
    write_json("failover-tls" if args.tls else "failover", res)
    return 0 if all(v == "PASS" for v in res["targets"].values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
