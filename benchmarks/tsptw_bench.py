"""TSPTW benchmark: our ACO vs PyVRP and VROOM (same time limit, same run), López-Ibáñez sets.

Targets (issue 3): Dumas n20-n60 100% feasible, mean gap <= 0.5% at <= 2 s;
Dumas / Gendreau / Ohlmann-Thomas n100-n200 100% feasible, mean gap <= 1% at <= 5 s.

    .venv/bin/python benchmarks/tsptw_bench.py --subset quick
    .venv/bin/python benchmarks/tsptw_bench.py --sets Dumas --min-n 20 --max-n 60 --limit 10

VROOM (pyvroom) takes no time budget: it runs at exploration level 5 on one thread to
the end of its search and its wall time is reported (benchmarks/vroom_peer.py);
--vroom-cap passes the time limit as its timeout instead. Its tour is
re-evaluated with our own evaluator. Either peer is skipped when not importable, or
with --no-pyvrp / --no-vroom.

Reads ../shared/benchmarks/tsptw (relative to the repo root); skips cleanly when absent.
Writes bench-out/tsptw.json. Timings are wall-clock on a shared machine: noisy.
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
DATA = ROOT.parent / "shared" / "benchmarks" / "tsptw"
sys.path.insert(0, str(ROOT))

from benchmarks.common import peer_summary, write_json  # noqa: E402
from benchmarks.vroom_peer import EXPLORATION, THREADS, solve_vroom, vroom_version  # noqa: E402
from planner.seq import warm_up  # noqa: E402
from planner.seq.evaluate import evaluate  # noqa: E402
from planner.tsptw import read_tsptw, solve_tsptw_file, to_seq  # noqa: E402

QUICK = [
    "Dumas/n20w20.001",
    "Dumas/n20w100.001",
    "Dumas/n40w40.001",
    "Dumas/n40w100.001",
    "Dumas/n60w20.001",
    "Dumas/n60w100.001",
    "Dumas/n100w40.001",
    "Dumas/n150w40.001",
    "Dumas/n200w40.001",
    "GendreauDumasExtended/n100w120.001",
    "OhlmannThomas/n150w140.001",
    "OhlmannThomas/n200w120.001",
]


def default_limit(n: int) -> float:
    return 2.0 if n <= 61 else 5.0


def pyvrp_solve(path: Path, seconds: float, seed: int) -> dict[str, Any] | None:
    try:
        from pyvrp import Model
        from pyvrp.stop import MaxRuntime
    except ImportError:
        return None
    inst = read_tsptw(path)
    n = inst.n
    m = Model()
    locs = [m.add_location(0.0, 0.0) for _ in range(n)]
    depot = m.add_depot(locs[0], tw_early=int(inst.earliest[0]), tw_late=int(inst.latest[0]))
    for i in range(1, n):
        m.add_client(locs[i], tw_early=int(inst.earliest[i]), tw_late=int(inst.latest[i]))
    m.add_vehicle_type(
        num_available=1,
        start_depot=depot,
        end_depot=depot,
        tw_early=int(inst.earliest[0]),
        tw_late=int(inst.latest[0]),
    )
    d = np.rint(inst.dist).astype(int)
    for i in range(n):
        for j in range(n):
            if i != j:
                m.add_edge(locs[i], locs[j], distance=int(d[i, j]), duration=int(d[i, j]))
    t0 = time.perf_counter()
    res = m.solve(stop=MaxRuntime(seconds), seed=seed, display=False)
    secs = time.perf_counter() - t0
    sol = res.best
    # PyVRP checks windows itself (time warp); its distance is the tour cost here
    return {"cost": float(sol.distance()), "feasible": bool(sol.is_feasible()), "seconds": secs}


def vroom_solve(path: Path, seconds: float | None) -> dict[str, Any] | None:
    """VROOM on the same integer data as ``pyvrp_solve`` (matrix rounded, windows truncated).

    Cost and feasibility come from our evaluator over VROOM's tour, in the file's
    units; VROOM's own cost is kept only to cross-check.
    """
    inst = read_tsptw(path)
    run = solve_vroom(
        np.rint(inst.dist).astype(int),
        earliest=inst.earliest.astype(int),
        latest=inst.latest.astype(int),
        vehicles=1,
        timeout=seconds,
    )
    if run is None:
        return None
    ev = evaluate(to_seq(inst), run.routes)
    tour = run.routes[0]
    served = len(set(tour))
    complete = served == inst.n - 1 and len(tour) == served and not run.unassigned
    return {
        "cost": float(ev.arc_cost),
        "feasible": bool(ev.feasible and complete),
        "served": served,
        "customers": inst.n - 1,
        "unassigned": run.unassigned,
        "violations": list(ev.violations[:5]),
        "vroom_cost": float(run.cost),
        "seconds": run.seconds,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--subset", choices=["quick", "all"], default="quick")
    ap.add_argument("--sets", default="Dumas,GendreauDumasExtended,OhlmannThomas")
    ap.add_argument("--min-n", type=int, default=0)
    ap.add_argument("--max-n", type=int, default=10_000)
    ap.add_argument("--limit", type=int, default=0, help="at most this many instances (0 = all)")
    ap.add_argument(
        "--time-limit", type=float, default=0.0, help="seconds (default 2 for n<=60, 5 above)"
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--pick", default="", help="only instances numbered so, e.g. 001,002")
    ap.add_argument("--no-pyvrp", action="store_true")
    ap.add_argument("--no-vroom", action="store_true")
    ap.add_argument(
        "--vroom-cap",
        action="store_true",
        help="stop VROOM at the time limit (default: it runs to the end of its search)",
    )
    ap.add_argument("--out", default=str(ROOT / "bench-out" / "tsptw.json"))
    args = ap.parse_args(argv)
    table = DATA / "best_known.csv"
    if not table.exists():
        print(f"skip: {table} not found")
        return 0
    rows = list(csv.DictReader(table.open()))
    sets = set(args.sets.split(","))
    chosen = []
    for r in rows:
        key = f"{r['set']}/{r['instance'].removesuffix('.txt')}"
        if r["set"] not in sets or not (args.min_n <= int(r["n_nodes"]) - 1 <= args.max_n):
            continue
        if args.subset == "quick" and key not in QUICK:
            continue
        if args.pick and not any(
            r["instance"].removesuffix(".txt").endswith("." + p) for p in args.pick.split(",")
        ):
            continue
        chosen.append(r)
    if args.limit:
        chosen = chosen[: args.limit]
    warm_up()
    results: list[dict[str, Any]] = []
    hdr = (
        f"{'instance':34} {'n':>4} {'best':>8} | {'ours':>8} {'gap%':>6} {'feas':>4} {'s':>5} | "
        f"{'pyvrp':>8} {'gap%':>6} {'s':>5} | {'vroom':>8} {'gap%':>6} {'s':>5}"
    )
    lines = [hdr, "-" * len(hdr)]
    for k, r in enumerate(chosen, 1):
        path = DATA / r["file"]
        n = int(r["n_nodes"]) - 1
        limit = args.time_limit or default_limit(n + 1)
        best = float(r["best_known_cost"])
        print(
            f"[{k}/{len(chosen)}] {r['set']}/{r['instance']} (n={n}, {limit:g} s)",
            file=sys.stderr,
            flush=True,
        )
        ours = solve_tsptw_file(path, seed=args.seed, time_limit=limit)
        ref = None if args.no_pyvrp else pyvrp_solve(path, limit, args.seed)
        vr = None if args.no_vroom else vroom_solve(path, limit if args.vroom_cap else None)
        gap = 100.0 * (ours["cost"] - best) / best
        res: dict[str, Any] = {
            "set": r["set"],
            "instance": r["instance"],
            "n": n,
            "best_known": best,
            "optimal": r["optimal"] == "yes",
            "time_limit": limit,
            "ours": {
                "cost": ours["cost"],
                "gap": gap,
                "feasible": ours["feasible"],
                "seconds": ours["seconds"],
            },
        }
        line = (
            f"{r['set'][:12] + '/' + r['instance']:34} {n:4d} {best:8.1f} | "
            f"{ours['cost']:8.1f} {gap:6.2f} {'yes' if ours['feasible'] else 'NO':>4} "
            f"{ours['seconds']:5.2f} |"
        )
        if ref is not None:
            rgap = 100.0 * (ref["cost"] - best) / best
            res["pyvrp"] = {**ref, "gap": rgap}
            line += f" {ref['cost']:8.1f} {rgap:6.2f} {ref['seconds']:5.2f}" + (
                "" if ref["feasible"] else " INFEAS"
            )
        line += " |"
        if vr is not None:
            vgap = 100.0 * (vr["cost"] - best) / best
            res["vroom"] = {**vr, "gap": vgap}
            line += (
                f" {vr['cost']:8.1f} {vgap:6.2f} {vr['seconds']:5.2f}"
                + ("" if vr["feasible"] else f" INFEAS served {vr['served']}/{vr['customers']}")
                + (
                    ""
                    if abs(vr["vroom_cost"] - vr["cost"]) < 0.5
                    else f" (VROOM says {vr['vroom_cost']:.0f})"
                )
            )
        results.append(res)
        lines.append(line)
        print(line, file=sys.stderr, flush=True)
    summary = []
    groups: dict[str, list[dict[str, Any]]] = {}
    for res in results:
        groups.setdefault(
            "n<=60" if res["n"] <= 60 else "n>=100" if res["n"] >= 100 else "60<n<100", []
        ).append(res)
    for g, rs in groups.items():
        feas = sum(r["ours"]["feasible"] for r in rs)
        s: dict[str, Any] = {
            "group": g,
            "count": len(rs),
            "feasible": feas,
            "mean_gap": statistics.mean(r["ours"]["gap"] for r in rs),
            "median_gap": statistics.median(r["ours"]["gap"] for r in rs),
            "mean_seconds": statistics.mean(r["ours"]["seconds"] for r in rs),
        }
        for peer in ("pyvrp", "vroom"):
            if all(peer in r for r in rs):
                s.update(peer_summary(rs, peer))
        s["max_gap"] = max(r["ours"]["gap"] for r in rs)
        summary.append(s)
        lines.append(
            f"{g}: {len(rs)} inst, ours feasible {feas}/{len(rs)}, mean gap {s['mean_gap']:.2f}%, "
            f"median {s['median_gap']:.2f}%, max {s['max_gap']:.2f}%, "
            f"mean {s['mean_seconds']:.2f} s"
            + (
                f"; pyvrp mean gap {s['pyvrp_mean_gap']:.2f}%, "
                f"median {s['pyvrp_median_gap']:.2f}%, max {s['pyvrp_max_gap']:.2f}%, "
                f"feasible {s['pyvrp_feasible']}/{len(rs)}"
                if "pyvrp_mean_gap" in s
                else ""
            )
            + (
                f"; vroom mean gap {s['vroom_mean_gap']:.2f}%, "
                f"median {s['vroom_median_gap']:.2f}%, max {s['vroom_max_gap']:.2f}%, "
                f"feasible {s['vroom_feasible']}/{len(rs)}, "
                f"mean {s['vroom_mean_seconds']:.2f} s, max {s['vroom_max_seconds']:.2f} s"
                if "vroom_mean_gap" in s
                else ""
            )
            + (
                f" (feasible only: mean gap {s['vroom_feasible_mean_gap']:.2f}%, "
                f"max {s['vroom_feasible_max_gap']:.2f}%)"
                if s.get("vroom_feasible_mean_gap") is not None and s["vroom_feasible"] < len(rs)
                else ""
            )
        )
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
