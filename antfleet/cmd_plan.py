"""`antfleet plan`: plan a problem file, or solve a TSPTW / Solomon VRPTW benchmark file."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from typing import Any

from antfleet.cli import CliError


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "plan",
        help="plan a problem file (or a TSPTW / Solomon benchmark file) and print the routes",
        description="Plan PROBLEM.json with the ACO planner and print a summary or JSON. "
        "With --tsptw or --solomon, solve that benchmark file instead.",
    )
    p.add_argument("problem", nargs="?", metavar="PROBLEM.json",
                   help="problem file (see deploy/examples/problem.json)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--time-limit", type=float, default=None, metavar="S",
                   help="wall-clock limit in seconds (default: the file's aco.time_limit_s; "
                   "benchmarks: 2)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a summary")
    bench = p.add_mutually_exclusive_group()
    bench.add_argument("--tsptw", metavar="FILE",
                       help="a TSPTW instance (Lopez-Ibanez/Dumas matrix format)")
    bench.add_argument("--solomon", metavar="FILE", help="a Solomon VRPTW instance")
    p.add_argument("--customers", type=int, choices=[25, 50, 100], default=None,
                   help="with --solomon: use the first N customers (default: all)")
    p.add_argument("--distance", choices=["exact", "truncated"], default="truncated",
                   help="with --solomon: Euclidean distances exact or truncated to one decimal")
    p.set_defaults(func=_plan)


def _check_time(limit: float | None) -> None:
    if limit is not None and not limit > 0:
        raise CliError(f"--time-limit: must be > 0 seconds (got {limit:g})")


def warm_kernels(who: str) -> None:
    """Load (or compile) the planner's kernels before any time limit starts counting."""
    from planner import jit

    if not jit.cache_is_warm():
        print(f"antfleet {who}: {jit.COMPILE_NOTE} ...", file=sys.stderr, flush=True)
    jit.warm(lambda s: print(f"antfleet {who}: still compiling ({s:.0f} s)",
                             file=sys.stderr, flush=True))


def _plan(args: argparse.Namespace) -> int:
    _check_time(args.time_limit)
    if args.tsptw or args.solomon:
        if args.problem:
            raise CliError("give either PROBLEM.json or --tsptw/--solomon, not both")
        return _bench(args)
    if args.customers is not None:
        raise CliError("--customers only applies with --solomon")
    if not args.problem:
        raise CliError("missing PROBLEM.json (or --tsptw FILE / --solomon FILE)")
    from planner.api import plan
    from planner.problem_file import load_problem
    from planner.seq import FirstOf, MaxIterations, MaxRuntime, NoImprovement

    problem, aco = load_problem(args.problem)
    warm_kernels("plan")
    limit = args.time_limit if args.time_limit is not None else aco.time_limit_s
    stop = FirstOf(MaxRuntime(limit), MaxIterations(aco.max_iterations),
                   NoImprovement(aco.no_improvement))
    result = plan(problem, stop, seed=args.seed, params=aco)
    if args.json:
        print(json.dumps(result_json(result), indent=2))
    else:
        print(summary(result))
    return 0


def _bench(args: argparse.Namespace) -> int:
    limit = args.time_limit if args.time_limit is not None else 2.0
    warm_kernels("plan")
    out: dict[str, Any]
    if args.tsptw:
        if args.customers is not None:
            raise CliError("--customers only applies with --solomon")
        from planner.tsptw import solve_tsptw_file

        out = solve_tsptw_file(args.tsptw, seed=args.seed, time_limit=limit)
    else:
        from planner.solomon import solve_solomon_file

        out = solve_solomon_file(args.solomon, customers=args.customers,
                                 distance=args.distance, time_limit=limit, seed=args.seed)
    # The benchmark result is JSON by nature; --json only affects indentation.
    print(json.dumps(out, indent=2 if args.json else None))
    return 0


def result_json(result: Any) -> dict[str, Any]:
    """A PlanResult as plain JSON types."""
    routes = {}
    for rid, route in result.routes.items():
        routes[rid] = {
            "tasks": [asdict(t) for t in route.tasks],
            "waypoints": [asdict(w) for w in route.waypoints],
            "metrics": asdict(route.metrics),
        }
    return {
        "served": result.served,
        "on_time": result.on_time,
        "tasks": result.metrics.tasks,
        "objective": result.objective,
        "metrics": asdict(result.metrics),
        "normalisers": asdict(result.normalisers),
        "routes": routes,
        "unserved": result.unserved,
        "iterations": result.iterations,
        "seconds": result.seconds,
        "total_seconds": result.total_seconds,
    }


def summary(result: Any) -> str:
    """A few lines a person reads: each robot's tasks with arrival times, then totals."""
    lines = []
    for rid, route in result.routes.items():
        stops = ", ".join(
            f"{t.task_id} @{t.arrival:.1f}s{'' if t.on_time else ' LATE'}" for t in route.tasks)
        lines.append(f"{rid}: {stops or '(idle)'}  [{route.metrics.length:.1f} m, "
                     f"{route.metrics.turns} turns]")
    for tid, reason in result.unserved.items():
        lines.append(f"unserved {tid}: {reason}")
    m = result.metrics
    lines.append(
        f"on time {m.on_time}/{m.tasks} ({m.completion_pct:.0f}%), F={result.objective:.4f}, "
        f"length {m.length:.1f} m, makespan {m.makespan:.1f} s, turns {m.turns}, "
        f"turning {m.turning_rad:.2f} rad, smoothness {m.curvature_std:.3f}; "
        f"{result.iterations} iterations in {result.seconds:.3f} s "
        f"(plan {result.total_seconds:.3f} s)")
    return "\n".join(lines)
