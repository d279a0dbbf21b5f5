"""`make bench`: every benchmark in its quick setting, one after another, with a summary.

Each benchmark runs as its own process (a crash in one does not hide the
others) and writes its own table and JSON under bench-out/; this script adds
bench-out/run_all.json with what ran, how long it took and how it exited.
Pass `--full` for the full settings (hours on 2 cores).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from collections.abc import Sequence

from benchmarks.common import REPO_ROOT, print_table, write_json

QUICK: list[tuple[str, list[str]]] = [
    ("roadmap_build", []),
    ("paper_sizes", ["--quick"]),
    ("tsptw_bench", ["--subset", "quick"]),
    ("vrptw_bench", ["--subset", "quick"]),
    ("analyze_bench", ["--repeat", "1"]),
    ("intake_latency", []),
    ("fuzz_intake", []),
    ("fleet_load", ["--quick"]),
    ("paper", ["--runs", "3", "--out", "bench-out/paper-quick"]),
]
FULL: list[tuple[str, list[str]]] = [
    ("roadmap_build", []),
    ("paper_sizes", []),
    ("tsptw_bench", ["--subset", "all"]),
    ("vrptw_bench", ["--subset", "all"]),
    ("analyze_bench", []),
    ("intake_latency", []),
    ("fuzz_intake", []),
    ("fleet_load", []),
    ("paper", ["--runs", "50", "--out", "bench-out/paper"]),
]


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="full settings instead of quick")
    ap.add_argument("--only", default="", help="comma-separated benchmark names")
    args = ap.parse_args(argv)
    plan = FULL if args.full else QUICK
    if args.only:
        wanted = set(args.only.split(","))
        plan = [p for p in plan if p[0] in wanted]
    rows = []
    for i, (name, extra) in enumerate(plan, 1):
        print(f"[{i}/{len(plan)}] benchmarks.{name} {' '.join(extra)}", flush=True)
        t0 = time.monotonic()
        code = subprocess.call([sys.executable, "-m", f"benchmarks.{name}", *extra],
                               cwd=REPO_ROOT)
        rows.append({"benchmark": name, "args": " ".join(extra), "exit": code,
                     "seconds": round(time.monotonic() - t0, 1)})
    print()
    print_table(rows, ["benchmark", "args", "exit", "seconds"])
    write_json("run_all", rows)
    return 1 if any(r["exit"] for r in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
