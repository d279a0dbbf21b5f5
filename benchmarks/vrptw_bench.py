"""Solomon VRPTW benchmark: our ACO vs PyVRP and VROOM (same time limit, same run).

Targets (issue 3, truncated-distance convention, distance objective): 25
customers <= 1% from best-known; 100 customers <= 3% at <= 30 s.

    .venv/bin/python benchmarks/vrptw_bench.py --subset quick
    .venv/bin/python benchmarks/vrptw_bench.py --customers 100 --instances C101,R101 --time-limit 30

VROOM (pyvroom) takes no time budget: it runs at exploration level 5 on one thread to
the end of its search and its wall time is reported (benchmarks/vroom_peer.py);
--vroom-cap passes the time limit as its timeout instead. Its routes are
re-evaluated with our own evaluator. Either peer is skipped when not importable, or
with --no-pyvrp / --no-vroom.

Reads ../shared/benchmarks/vrptw (relative to the repo root); skips cleanly when absent.
Writes bench-out/vrptw.json. Timings are wall-clock on a shared machine: noisy.
"""

from __future__ import annotations

import argparse
import csv
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT.parent / "shared" / "benchmarks" / "vrptw"
sys.path.insert(0, str(ROOT))

from benchmarks.common import peer_summary, write_json  # noqa: E402
from benchmarks.vroom_peer import EXPLORATION, THREADS, solve_vroom, vroom_version  # noqa: E402
from planner.seq import warm_up  # noqa: E402
from planner.seq.evaluate import evaluate  # noqa: E402
from planner.solomon import distances, read_solomon, solve_solomon_file, to_seq  # noqa: E402

QUICK = ["C101", "R101", "RC101", "C201", "R201", "RC201"]


def pyvrp_solve(path: Path, customers: int, seconds: float, seed: int) -> dict[str, Any] | None:
    """PyVRP on integer distances x10 (truncated convention is exact in tenths)."""
    try:
        from pyvrp import Model
        from pyvrp.stop import MaxRuntime
    except ImportError:
        return None
    inst = read_solomon(path, customers)
    d10 = np.rint(distances(inst, "truncated") * 10).astype(int)
    m = Model()
    locs = [m.add_location(float(x), float(y)) for x, y in inst.xy]
    depot = m.add_depot(locs[0], tw_early=int(inst.ready[0] * 10), tw_late=int(inst.due[0] * 10))
    for i in range(1, inst.n):
        m.add_client(
            locs[i],
            delivery=int(inst.demand[i]),
            service_duration=int(inst.service[i] * 10),
            tw_early=int(inst.ready[i] * 10),
            tw_late=int(inst.due[i] * 10),
        )
    m.add_vehicle_type(
        num_available=inst.vehicles,
        capacity=int(inst.capacity),
        start_depot=depot,
        end_depot=depot,
        tw_early=int(inst.ready[0] * 10),
        tw_late=int(inst.due[0] * 10),
    )
    for i in range(inst.n):
        for j in range(inst.n):
            if i != j:
                m.add_edge(locs[i], locs[j], distance=int(d10[i, j]), duration=int(d10[i, j]))
    t0 = time.perf_counter()
    res = m.solve(stop=MaxRuntime(seconds), seed=seed, display=False)
    secs = time.perf_counter() - t0
    sol = res.best
    return {
        "distance": sol.distance() / 10.0,
        "vehicles": sol.num_routes(),
        "feasible": bool(sol.is_feasible()),
        "seconds": secs,
    }


def vroom_solve(path: Path, customers: int, seconds: float | None) -> dict[str, Any] | None:
    """VROOM on the same integer data as ``pyvrp_solve`` (x10, times truncated to int).

    Distance and feasibility come from our evaluator over VROOM's routes, in the
    file's units; VROOM's own cost is kept only to cross-check.
    """
    inst = read_solomon(path, customers)
    d10 = np.rint(distances(inst, "truncated") * 10).astype(int)
    run = solve_vroom(
        d10,
        earliest=np.array([int(t * 10) for t in inst.ready]),
        latest=np.array([int(t * 10) for t in inst.due]),
        service=np.array([int(t * 10) for t in inst.service]),
        demand=inst.demand.astype(int),
        capacity=int(inst.capacity),
        vehicles=inst.vehicles,
        timeout=seconds,
    )
    if run is None:
        return None
    ev = evaluate(to_seq(inst, "truncated"), run.routes)
    visited = [j for r in run.routes for j in r]
    served = len(set(visited))
    complete = served == inst.n - 1 and len(visited) == served and not run.unassigned
    return {
        "distance": round(float(ev.arc_cost), 1),
        "vehicles": sum(1 for r in run.routes if r),
        "feasible": bool(ev.feasible and complete),
        "served": served,
        "customers": inst.n - 1,
        "unassigned": run.unassigned,
        "violations": list(ev.violations[:5]),
        "vroom_cost": run.cost / 10.0,
        "seconds": run.seconds,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--subset", choices=["quick", "all"], default="quick")
    ap.add_argument("--instances", default="", help="comma-separated names (overrides --subset)")
    ap.add_argument("--customers", default="25,100", help="comma-separated: 25, 50, 100")
    ap.add_argument("--limit", type=int, default=0, help="at most this many runs (0 = all)")
    ap.add_argument(
        "--time-limit", type=float, default=0.0, help="seconds (default 5 for 25, 30 else)"
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-pyvrp", action="store_true")
    ap.add_argument("--no-vroom", action="store_true")
    ap.add_argument(
        "--vroom-cap",
        action="store_true",
        help="stop VROOM at the time limit (default: it runs to the end of its search)",
    )
    ap.add_argument("--out", default=str(ROOT / "bench-out" / "vrptw.json"))
    args = ap.parse_args(argv)
    table = DATA / "best_known.csv"
    if not table.exists():
        print(f"skip: {table} not found")
        return 0
    sizes = [int(c) for c in args.customers.split(",")]
    names = (
        args.instances.split(",") if args.instances else (QUICK if args.subset == "quick" else None)
    )
    rows = [
        r
        for r in csv.DictReader(table.open())
        if r["distance_convention"] == "truncated_1_decimal"
        and int(r["customers"]) in sizes
        and (names is None or r["instance"] in names)
    ]
    # R110.25 has two rows (4 and 5 vehicles): keep the lower distance
    best_rows: dict[tuple[str, int], dict[str, str]] = {}
    for r in rows:
        key = (r["instance"], int(r["customers"]))
        if key not in best_rows or float(r["best_known_distance"]) < float(
            best_rows[key]["best_known_distance"]
        ):
            best_rows[key] = r
    chosen = sorted(best_rows.values(), key=lambda r: (int(r["customers"]), r["instance"]))
    if args.limit:
        chosen = chosen[: args.limit]
    hdr = (
        f"{'instance':10} {'cust':>4} {'veh':>3} {'best':>8} | {'veh':>3} {'ours':>8} {'gap%':>6} "
        f"{'feas':>4} {'s':>5} | {'veh':>3} {'pyvrp':>8} {'gap%':>6} {'s':>5} | "
        f"{'veh':>3} {'vroom':>8} {'gap%':>6} {'s':>5}"
    )
    lines = [hdr, "-" * len(hdr)]
    warm_up()
    results = []
    for k, r in enumerate(chosen, 1):
        cust = int(r["customers"])
        path = DATA / "solomon" / f"{r['instance']}.txt"
        limit = args.time_limit or (5.0 if cust <= 25 else 30.0)
        best = float(r["best_known_distance"])
        print(
            f"[{k}/{len(chosen)}] {r['instance']}.{cust} ({limit:g} s)", file=sys.stderr, flush=True
        )
        ours = solve_solomon_file(path, cust, "truncated", limit, args.seed)
        gap = 100.0 * (ours["distance"] - best) / best
        res: dict[str, Any] = {
            "instance": r["instance"],
            "customers": cust,
            "best_known": best,
            "best_vehicles": int(r["vehicles"]),
            "time_limit": limit,
            "ours": {k2: ours[k2] for k2 in ("vehicles", "distance", "feasible", "seconds")}
            | {"gap": gap},
        }
        line = (
            f"{r['instance']:10} {cust:4d} {int(r['vehicles']):3d} {best:8.1f} | "
            f"{ours['vehicles']:3d} {ours['distance']:8.1f} {gap:6.2f} "
            f"{'yes' if ours['feasible'] else 'NO':>4} {ours['seconds']:5.1f} |"
        )
        ref = None if args.no_pyvrp else pyvrp_solve(path, cust, limit, args.seed)
        if ref is not None:
            rgap = 100.0 * (ref["distance"] - best) / best
            res["pyvrp"] = ref | {"gap": rgap}
            line += (
                f" {ref['vehicles']:3d} {ref['distance']:8.1f} {rgap:6.2f} {ref['seconds']:5.1f}"
                + ("" if ref["feasible"] else " INFEAS")
            )
        line += " |"
        vr = None if args.no_vroom else vroom_solve(path, cust, limit if args.vroom_cap else None)
        if vr is not None:
            vgap = 100.0 * (vr["distance"] - best) / best
            res["vroom"] = vr | {"gap": vgap}
            line += (
                f" {vr['vehicles']:3d} {vr['distance']:8.1f} {vgap:6.2f} {vr['seconds']:5.1f}"
                + ("" if vr["feasible"] else f" INFEAS served {vr['served']}/{vr['customers']}")
                + (
                    ""
                    if abs(vr["vroom_cost"] - vr["distance"]) < 0.05
                    else f" (VROOM says {vr['vroom_cost']:.1f})"
                )
            )
        results.append(res)
        lines.append(line)
        print(line, file=sys.stderr, flush=True)
    summary = []
    for cust in sizes:
        rs = [x for x in results if x["customers"] == cust]
        if not rs:
            continue
        s: dict[str, Any] = {
            "customers": cust,
            "count": len(rs),
            "feasible": sum(x["ours"]["feasible"] for x in rs),
            "mean_gap": statistics.mean(x["ours"]["gap"] for x in rs),
            "median_gap": statistics.median(x["ours"]["gap"] for x in rs),
            "max_gap": max(x["ours"]["gap"] for x in rs),
        }
        text = (
            f"{cust} customers: {len(rs)} inst, ours feasible {s['feasible']}/{len(rs)}, "
            f"mean gap {s['mean_gap']:.2f}%, median {s['median_gap']:.2f}%, max {s['max_gap']:.2f}%"
        )
        if all("pyvrp" in x for x in rs):
            s.update(peer_summary(rs, "pyvrp"))
            text += (
                f"; pyvrp feasible {s['pyvrp_feasible']}/{len(rs)}, mean "
                f"{s['pyvrp_mean_gap']:.2f}%, median {s['pyvrp_median_gap']:.2f}%, "
                f"max {s['pyvrp_max_gap']:.2f}%"
            )
        if all("vroom" in x for x in rs):
            s.update(peer_summary(rs, "vroom"))
            text += (
                f"; vroom feasible {s['vroom_feasible']}/{len(rs)}, mean "
                f"{s['vroom_mean_gap']:.2f}%, median {s['vroom_median_gap']:.2f}%, "
                f"max {s['vroom_max_gap']:.2f}%, mean {s['vroom_mean_seconds']:.1f} s, "
                f"max {s['vroom_max_seconds']:.1f} s"
            )
            if s["vroom_feasible_mean_gap"] is not None and s["vroom_feasible"] < len(rs):
                text += (
                    f" (feasible only: mean {s['vroom_feasible_mean_gap']:.2f}%, "
                    f"max {s['vroom_feasible_max_gap']:.2f}%)"
                )
        summary.append(s)
        lines.append(text)
    print("\n".join(lines))
    peers = {
        "vroom": {
            "version": vroom_version(),
            "exploration": EXPLORATION,
            "threads": THREADS,
            "capped_at_time_limit": args.vroom_cap,
        }
    }
    out = write_json(Path(args.out), {"results": results, "summary": summary, "peers": peers})
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
