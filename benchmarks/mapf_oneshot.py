"""One-shot MAPF on MovingAI warehouse maps: PBS against prioritised planning (PP).

For each map, scenario kind (MovingAI's `random` and `even`) and agent count N,
the first N agents of a few scenarios are solved by both, each with a fresh
distance cache and a per-instance time budget; PP uses the scenario's agent
order. Reported: success rate, mean sum of costs over the instances both solved
(and its ratio to the sum of 4-connected BFS distances, a lower bound), and mean
runtime over all runs.
Target: PBS success rate >= PP's at every size.

    python -m benchmarks.mapf_oneshot [--quick] [--kinds random,even]
"""

from __future__ import annotations

import argparse
import statistics
from typing import Any

from planner.mapf import (
    Budget,
    DistanceCache,
    MapfResult,
    pbs,
    prioritised,
    read_grid,
    read_scen,
    scen_problem,
)

MAPS = ("warehouse-10-20-10-2-1", "warehouse-20-40-10-2-1")
TARGET = "PBS success rate >= prioritised at every size"


def _run(solver: str, problem: Any, seconds: float) -> MapfResult:
    cache = DistanceCache(problem.graph)
    stop = Budget(max_nodes=None, seconds=seconds)
    return (pbs if solver == "pbs" else prioritised)(problem, stop=stop, cache=cache)


def main(argv: list[str] | None = None) -> int:
    from benchmarks.common import print_table, shared_benchmarks, write_json

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one size pair, two scenarios")
    ap.add_argument("--seconds", type=float, default=None, help="budget per instance")
    ap.add_argument("--kinds", default="random,even", help="MovingAI scenario kinds")
    args = ap.parse_args(argv)
    root = shared_benchmarks("mapf")
    if root is None:
        print("mapf_oneshot: ../shared/benchmarks/mapf is absent; skipped")
        return 0
    sizes = (10, 25) if args.quick else (10, 25, 50, 100)
    scens = (1, 2) if args.quick else (1, 2, 3, 4, 5)
    seconds = args.seconds or (5.0 if args.quick else 10.0)
    rows: list[dict[str, Any]] = []
    runs: list[dict[str, Any]] = []
    kinds = [k for k in args.kinds.split(",") if k]
    for kind, name in ((kind, name) for kind in kinds for name in MAPS):
        grid = read_grid(root / "maps" / f"{name}.map")
        for n in sizes:
            out: dict[str, list[MapfResult]] = {"pbs": [], "pp": []}
            bounds = []
            for k in scens:
                scen = read_scen(root / f"scen-{kind}" / f"{name}-{kind}-{k}.scen")
                problem = scen_problem(grid, scen, n, max_steps=4 * sum(grid.ids.shape))
                cache = DistanceCache(problem.graph)
                bounds.append(sum(cache.to(a.goal)[a.start] for a in problem.agents))
                for solver in out:
                    r = _run(solver, problem, seconds)
                    out[solver].append(r)
                    runs.append({"map": name, "kind": kind, "agents": n, "scen": k,
                                 "solver": solver,
                                 "solved": r.solved, "soc": r.sum_of_costs,
                                 "seconds": r.seconds, "nodes": r.nodes,
                                 "expansions": r.expansions, "reason": r.reason})
            both = [i for i in range(len(scens)) if out["pbs"][i].solved and out["pp"][i].solved]
            for solver, res in out.items():
                socs = [res[i].sum_of_costs or 0 for i in both]
                rows.append({
                    "map": name, "kind": kind, "agents": n, "solver": solver,
                    "runs": len(res),
                    "success": sum(r.solved for r in res) / len(res),
                    "soc_both": statistics.mean(socs) if socs else "-",
                    "soc/lb": (sum(socs) / sum(bounds[i] for i in both)) if both else "-",
                    "mean_s": statistics.mean(r.seconds for r in res),
                    "max_nodes": max(r.nodes for r in res)})
    print_table(rows, ["map", "kind", "agents", "solver", "runs", "success", "soc_both",
                       "soc/lb", "mean_s", "max_nodes"])
    ok = all(p["success"] >= q["success"] for p, q in zip(rows[::2], rows[1::2], strict=True))
    targets = {TARGET: "PASS" if ok else "MISS"}
    print(targets)
    write_json("mapf_oneshot", {"quick": args.quick, "kinds": kinds,
                                "seconds_per_instance": seconds,
                                "sizes": sizes, "scenarios": scens, "summary": rows,
                                "runs": runs, "targets": targets})
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
