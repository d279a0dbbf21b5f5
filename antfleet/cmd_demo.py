"""`antfleet demo`: the embedded end-to-end demo (what `make demo` runs)."""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

from antfleet.cmd_up import add_web_args
from antfleet.demo import DEMO_SPEED, run_demo


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "demo", help="run the end-to-end demo: 4 robots, ~30 orders, MCAP, analysis",
        description="Start a router, the dispatcher, the recorder and simulated robots on a "
        "free local port, stream time-windowed orders through them, wait for every order to "
        "end, stop everything, and print the analysis of the recorded MCAP.")
    p.add_argument("--out", default="demo-out", metavar="DIR",
                   help="where the MCAP, plots, CSV tables and process logs go")
    p.add_argument("--robots", type=int, default=4, metavar="N", help="simulated robots")
    p.add_argument("--orders", type=int, default=30, metavar="N", help="orders to stream")
    p.add_argument("--speed", type=float, default=DEMO_SPEED, metavar="X",
                   help="fleet speed factor (fleet seconds per wall second)")
    p.add_argument("--seed", type=int, default=7, help="seed of the order stream")
    add_web_args(p)  # with --web the fleet keeps running after the orders, until Ctrl-C
    p.set_defaults(func=_run)


def _until_stopped() -> None:
    """Keep the fleet (and its dashboard) running until Ctrl-C, SIGTERM or SIGHUP."""
    from antfleet.signals import stop_event

    stop_event(grace_s=None).wait()  # the launcher bounds each child's stop itself


def _run(args: argparse.Namespace) -> int:
    from antfleet.cli import main

    out = Path(args.out)
    res = run_demo(out, robots=args.robots, speed=args.speed, n_orders=args.orders,
                   seed=args.seed, web=args.web, web_allow_submit=args.web_allow_submit,
                   hold=_until_stopped if args.web else None)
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
