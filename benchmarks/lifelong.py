"""Lifelong MAPF on MovingAI warehouse maps: windowed PBS against prioritised planning (PP).

RHCR-style runs (`planner.mapf.lifelong`): replan every h = 5 steps with
conflicts counted w = 10 steps ahead. h = 5 is RHCR's warehouse setting; w
must be >= h for the executed steps to be checked, and w = 2h lets a plan
see a little past what it commits to (so agents do not walk into a head-on
meeting just beyond the executed part) while keeping each PBS round small.
Goals are drawn from the shelf-side cells (free cells beside a shelf). Both
solvers run on identical seeds, hence identical starts and task streams.

One step is taken as one fleet second, so a plan must be ready within the h
steps the fleet is executing (the commit horizon). The solver's stop fires at
80 % of it (`ROUND_BUDGET`): the stop is checked between low-level searches,
and the one running when it fires finishes (seen: 5.5 s rounds with the stop
at the full 5 s). A round that runs out is a failed round and every agent
waits. Each run also has a total planning cap (`--run-seconds`),
past which it ends unfinished, to bound the benchmark's wall time.

Targets: PBS throughput >= PP's at every size (mean over seeds); PBS fails no
round at 100 agents on warehouse-10-20-10-2-1; PBS's longest planning round is
under the commit horizon at every size.

    python -m benchmarks.lifelong [--quick]
"""

from __future__ import annotations

import argparse
import statistics
from typing import Any

import numpy as np

from planner.mapf import Budget, read_grid
from planner.mapf.lifelong import (
    LifelongParams,
    LifelongResult,
    shelf_side_cells,
    simulate,
    solve_pbs,
    solve_prioritised,
)

H, W = 5, 10
STEP_SECONDS = 1.0  # assumption: one step = one fleet second
ROUND_BUDGET = 0.8 * H * STEP_SECONDS  # s; the stop, leaving room for the search under way
SOLVERS = {"pbs": solve_pbs, "pp": solve_prioritised}
MAIN_MAP = "warehouse-10-20-10-2-1"
# (map, steps): the larger map's rounds cost about twice as much, so fewer steps.
FULL = ((MAIN_MAP, 500), ("warehouse-20-40-10-2-1", 300))
QUICK = ((MAIN_MAP, 100),)


def _summary(name: str, n: int, solver: str, runs: list[LifelongResult]) -> dict[str, Any]:
    rounds = sum(r.rounds for r in runs)
    seconds = [s for r in runs for s in r.plan_seconds]
    return {
        "map": name, "agents": n, "solver": solver, "seeds": len(runs),
        "throughput": statistics.mean(r.throughput for r in runs),
        "failed": f"{sum(r.failed_rounds for r in runs)}/{rounds}",
        "failed_rounds": sum(r.failed_rounds for r in runs),
        "mean_s": statistics.mean(seconds) if seconds else 0.0,
        "max_s": max(seconds, default=0.0),
        "longest_wait": max(r.longest_wait for r in runs),
        "finished": f"{sum(r.finished for r in runs)}/{len(runs)}",
        "collisions": sum(r.collisions + r.invalid_moves for r in runs)}


def _targets(rows: list[dict[str, Any]]) -> dict[str, str]:
    pbs = {(r["map"], r["agents"]): r for r in rows if r["solver"] == "pbs"}
    pp = {(r["map"], r["agents"]): r for r in rows if r["solver"] == "pp"}
    horizon = H * STEP_SECONDS
    at_100 = pbs.get((MAIN_MAP, 100))
    return {
        "PBS throughput >= prioritised at every size":
            "PASS" if all(pbs[k]["throughput"] >= pp[k]["throughput"] for k in pbs) else "MISS",
        f"no failed round at 100 agents on {MAIN_MAP} (PBS)":
            "-" if at_100 is None else "PASS" if at_100["failed_rounds"] == 0 else "MISS",
        f"PBS longest planning round under the commit horizon ({horizon:g} s)":
            "PASS" if all(r["max_s"] < horizon for r in pbs.values()) else "MISS",
        "no collision in any executed step":
            "PASS" if all(r["collisions"] == 0 for r in rows) else "MISS",
    }


def main(argv: list[str] | None = None) -> int:
    from benchmarks.common import print_table, shared_benchmarks, write_json

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one map, 10/25 agents, one seed")
    ap.add_argument("--seeds", type=int, default=None, help="seeds per size")
    ap.add_argument("--run-seconds", type=float, default=120.0,
                    help="total planning seconds per run before it ends unfinished")
    args = ap.parse_args(argv)
    root = shared_benchmarks("mapf", "maps")
    if root is None:
        print("lifelong: ../shared/benchmarks/mapf/maps is absent; skipped")
        return 0
    plan = QUICK if args.quick else FULL
    sizes = (10, 25) if args.quick else (25, 50, 100)
    seeds = range(args.seeds or (1 if args.quick else 3))
    stop = Budget(max_nodes=None, seconds=ROUND_BUDGET)
    rows: list[dict[str, Any]] = []
    runs: list[dict[str, Any]] = []
    for name, steps in plan:
        grid = read_grid(root / f"{name}.map")
        tasks = shelf_side_cells(grid)
        for n in sizes:
            params = LifelongParams(n, steps, H, W, max_seconds=args.run_seconds)
            for solver, solve in SOLVERS.items():
                out = []
                for seed in seeds:
                    r = simulate(grid.adjacency, tasks, solve, params,
                                 np.random.default_rng(seed), stop)
                    out.append(r)
                    runs.append({"map": name, "agents": n, "solver": solver, "seed": seed,
                                 "steps": r.steps, "goals": r.goals_reached,
                                 "throughput": r.throughput, "rounds": r.rounds,
                                 "failed_rounds": r.failed_rounds,
                                 "mean_s": r.mean_plan_seconds, "max_s": r.max_plan_seconds,
                                 "longest_wait": r.longest_wait, "collisions": r.collisions,
                                 "invalid_moves": r.invalid_moves, "finished": r.finished,
                                 "failures": list(r.failures[:5])})
                rows.append(_summary(name, n, solver, out))
                print(f"  {name} {n} {solver}: {rows[-1]['throughput']:.1f} /100 steps",
                      flush=True)
    print_table(rows, ["map", "agents", "solver", "seeds", "throughput", "failed", "mean_s",
                       "max_s", "longest_wait", "finished", "collisions"])
    targets = _targets(rows)
    for k, v in targets.items():
        print(f"{v}  {k}")
    write_json("lifelong", {
        "quick": args.quick, "replan_every": H, "window": W, "step_seconds": STEP_SECONDS,
        "round_budget_seconds": ROUND_BUDGET, "horizon_seconds": H * STEP_SECONDS,
        "run_seconds": args.run_seconds,
        "maps": [{"map": m, "steps": s} for m, s in plan], "sizes": sizes,
        "seeds": list(seeds), "tasks": "shelf-side cells", "summary": rows, "runs": runs,
        "targets": targets})
    return 0 if all(v != "MISS" for v in targets.values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
