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


def _analyse(mcap: Path, out: Path) -> bool:
    """Print the run's analysis, write its plots and CSV; False if footprints overlapped
    (issue 20: the demo keeps every pair of robots apart, checked from the MCAP)."""
    from antfleet.cli import CliError
    from fleetlog.analyze import analyze, format_analysis, load_run, write_csv
    from fleetlog.errors import FleetLogError
    from fleetlog.plots import write_plots

    try:
        run = load_run(mcap)
        result = analyze(run)
        print(format_analysis(result))
        written = write_csv(result, out / "csv") + write_plots(run, result, out / "plots")
    except FleetLogError as exc:
        raise CliError(str(exc)) from None
    print("wrote " + ", ".join(written))
    c = result.clearance
    if c is not None and c.overlap:
        print(f"demo: FAILED: the footprints of {c.robots[0]} and {c.robots[1]} overlapped "
              f"at t={c.t:.2f} s")
        return False
    return True


def _run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    res = run_demo(out, robots=args.robots, speed=args.speed, n_orders=args.orders,
                   seed=args.seed, web=args.web, web_allow_submit=args.web_allow_submit,
                   hold=_until_stopped if args.web else None)
    counts = Counter(res.final_states.values())
    print(f"demo: {res.accepted} orders accepted, {res.rejected} rejected, finished in "
          f"{res.wall_seconds:.1f} s wall: " + ", ".join(f"{k}={v}" for k, v in
                                                         sorted(counts.items())))
    apart = _analyse(res.mcap, out)
    print(f"demo: log {res.mcap}, plots in {out / 'plots'}, tables in {out / 'csv'}, "
          f"process logs in {res.run_dir}")
    unfinished = counts.get("unfinished", 0)
    return 0 if apart and not unfinished else 1
