"""`antfleet bench paper`: the paper's Tables I-II and Figs. 1-2 (code in antfleet/paperbench/)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("bench", help="run a benchmark (the paper's experiment)")
    which = p.add_subparsers(dest="bench", metavar="BENCH")
    paper = which.add_parser("paper", help="the paper's experiment: six methods, Tables I-II, "
                             "Figs. 1-2")
    paper.add_argument("--runs", type=int, default=50, help="scenarios (default 50)")
    paper.add_argument("--tasks", default="5-20", metavar="LO-HI",
                       help="tasks per scenario, drawn uniformly (default 5-20)")
    paper.add_argument("--seed", type=int, default=0)
    paper.add_argument("--out", default="bench-paper", metavar="DIR")
    paper.add_argument("--iterations", type=int, default=None,
                       help="ACO iterations per run (GA/PSO get the same evaluations)")
    paper.add_argument("--fig2-iterations", type=int, default=None)
    paper.add_argument("--max-speed", type=float, default=1.0, metavar="M_S",
                       help="robot speed, reached in 1 s (default 1.0 m/s, the fleet default)")
    paper.add_argument("--rotation-rate", type=float, default=1.5707963267948966,
                       metavar="RAD_S", help="rotation in place (default pi/2 rad/s)")
    paper.add_argument("--robots", type=int, default=1,
                       help="robots, one per dock (default 1, as the paper's Fig. 1)")
    paper.set_defaults(func=_paper)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])


def _paper(args: argparse.Namespace) -> int:
    from antfleet.cli import CliError
    from antfleet.paperbench import run as bp
    from antfleet.paperbench.tables import table1_md, table2_md

    try:
        tasks = bp.parse_range(args.tasks)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    if args.runs < 1:
        raise CliError(f"--runs: must be >= 1 (got {args.runs})")
    try:
        kin = bp.kinematics(args.max_speed, args.rotation_rate)
    except ValueError as exc:  # pydantic: names the field and the bound
        raise CliError(f"--max-speed/--rotation-rate: {exc}") from None
    if not 1 <= args.robots <= 4:
        raise CliError(f"--robots: the paper map has 4 docks, expected 1..4 (got {args.robots})")
    out = Path(args.out)
    res = bp.run_benchmark(
        out, args.runs, tasks, args.seed,
        iterations=args.iterations if args.iterations is not None else bp.TABLE_ITERATIONS,
        fig2_iterations=(args.fig2_iterations if args.fig2_iterations is not None
                         else bp.FIG2_ITERATIONS),
        kin=kin, robots=args.robots,
        progress=lambda s: print(s, file=sys.stderr, flush=True))
    print(table1_md(res["table1"]))
    print(table2_md(res["table2"]))
    print(f"wrote table1.csv/.md, table2.csv/.md, runs.csv, fig1.png, fig2.png to {out} "
          f"({res['seconds']:.0f} s)")
    return 0
