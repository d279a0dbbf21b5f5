"""Soak: 100,000 submit/cancel cycles through the dispatcher core; memory must stay flat.

The core runs as the service runs it, with its SQLite journal (the archive of final
orders) in a temporary folder; only the bus is left out (an in-process loop), so the
run measures the dispatcher's own memory and not the transport's. RSS is read from
/proc at checkpoints; the target is growth of at most 5 % or 10 MiB (whichever is larger) from
the first checkpoint after warm-up to the end.

    python -m benchmarks.soak [--cycles 100000]
"""

from __future__ import annotations

import argparse
import gc
import tempfile
import time
from pathlib import Path

from dispatcher.core import CancelRequested, DispatcherCore, OrderSubmitted, Persist, Tick
from dispatcher.journal import Journal
from dispatcher.service import robot_starts
from planner.maps import load_map
from planner.roadmap import build_roadmap
from schemas.config import default_fleet
from schemas.fleet import FleetClock
from schemas.orders import CancelRequest, Order, TaskSpec, TimeWindow

WARM_UP = 10_000


def rss_mib() -> float:
    """Resident set size of this process, from /proc/self/status."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc/self/status")


def main(argv: list[str] | None = None) -> int:
    from benchmarks.common import print_table, write_json

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=100_000)
    args = ap.parse_args(argv)
    cfg = default_fleet(4)
    grid = load_map(cfg.map, None)
    roadmap = build_roadmap(grid, cfg.robots[0].footprint, cfg.roadmap)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        journal = Journal(Path(tmp) / "soak.db")
        core = DispatcherCore(cfg, FleetClock(epoch=time.time(), speed=10.0), roadmap,
                              robot_starts(cfg, roadmap), archive=journal)
        t0 = time.monotonic()
        for i in range(args.cycles):
            now = i * 0.01
            o = Order(order_id=f"soak-{i}", tasks=[TaskSpec(
                task_id="t", station="s01", window=TimeWindow(earliest=0, latest=900))])
            for ev in (OrderSubmitted(now, 2 * i, o.to_bytes()),
                       CancelRequested(now, 2 * i + 1,
                                       CancelRequest(order_id=o.order_id).to_bytes())):
                for cmd in core.handle(ev):
                    if isinstance(cmd, Persist):
                        journal.write(cmd.ops)
            if i % 1000 == 0:
                core.handle(Tick(now))
            if (i + 1) % 10_000 == 0 or i + 1 == args.cycles:
                gc.collect()
                rows.append({"cycles": i + 1, "rss_mib": rss_mib(), "book": len(core.book),
                             "seconds": time.monotonic() - t0})
                print(f"soak: {i + 1} cycles, RSS {rows[-1]['rss_mib']:.1f} MiB, "
                      f"{len(core.book)} orders in memory", flush=True)
        journal.close()
    print_table(rows, ["cycles", "rss_mib", "book", "seconds"])
    base = next((r for r in rows if r["cycles"] >= WARM_UP), rows[0])
    growth = rows[-1]["rss_mib"] - base["rss_mib"]
    flat = growth <= max(0.05 * base["rss_mib"], 10.0)
    result = {"cycles": args.cycles, "checkpoints": rows, "rss_before_mib": base["rss_mib"],
              "rss_after_mib": rows[-1]["rss_mib"], "growth_mib": growth,
              "targets": {"RSS flat after warm-up (<= 5 % or 10 MiB)": "PASS" if flat else "MISS"}}
    print(result["targets"], f"growth {growth:.1f} MiB")
    write_json("soak", result)
    return 0 if flat else 1


if __name__ == "__main__":
    raise SystemExit(main())
