"""`antfleet demo`: the embedded end-to-end demo (what `make demo` runs)."""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

from antfleet.demo import run_demo


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("demo", help="run the end-to-end demo: 4 robots, ~30 orders, MCAP, analysis")
    p.add_argument("--out", default="demo-out", metavar="DIR")
    p.add_argument("--robots", type=int, default=4)
    p.add_argument("--orders", type=int, default=30)
    p.add_argument("--speed", type=float, default=20.0)
    p.add_argument("--seed", type=int, default=7)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from antfleet.cli import main

    out = Path(args.out)
    res = run_demo(out, robots=args.robots, speed=args.speed, n_orders=args.orders,
                   seed=args.seed)
    counts = Counter(res.final_states.values())
    print(f"demo: {res.accepted} orders accepted, {res.rejected} rejected, finished in "
          f"{res.wall_seconds:.1f} s wall: " + ", ".join(f"{k}={v}" for k, v in
                                                         sorted(counts.items())))
    plots = out / "plots"
    rc = main(["analyze", str(res.mcap), "--plot", str(plots), "--csv", str(out / "csv")])
    print(f"demo: log {res.mcap}, plots in {plots}, tables in {out / 'csv'}, "
          f"process logs in {res.run_dir}")
    unfinished = counts.get("unfinished", 0)
    return 1 if rc or unfinished else 0
