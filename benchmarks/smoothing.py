"""Shortcut smoothing against stop-turn-go on the paper's scenarios (issue 20, stage 1).

The same scenarios as `antfleet bench paper` (antfleet/paperbench/scenarios.py: the
paper's warehouse, robots at the docks, 5-20 tasks with windows in 5-30 s), planned by
the ACO as Table I runs it (200 iterations, 20 ants, same seed) on two roadmaps that
differ only in `[roadmap] smoothing`: "none" (the lattice, stop-turn-go) and
"shortcut". Reported per mode and fleet size: f1 length, f3 turning count, total
turning, f4, completion (% of tasks served in their windows), makespan; and the
cost of the leg tables (`planner.api.prepare`) from a cold leg cache and from a warm
one, and the whole `plan()` call with the ACO at the dispatcher's budget cut to 0.2 s
(as benchmarks/paper_sizes.py) from a warm cache. `--hybrid` also runs Hybrid A* on
the same scenarios (its completion is the issue's 4-robot target).

Targets (issue 20): f3 at least 50 % lower than stop-turn-go; the whole planning call
<= 0.5 s at paper sizes. Wall times on a shared machine: the load is printed beside them.

    python -m benchmarks.smoothing [--runs 10] [--robots 1 4] [--out bench-out/smoothing]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import time
from pathlib import Path
from typing import Any

from antfleet.paperbench.methods import prepare, run_aco, run_path_planner
from antfleet.paperbench.run import warm_up
from antfleet.paperbench.scenarios import (
    FOOTPRINT,
    TABLE_ITERATIONS,
    Context,
    make_context,
    make_scenario,
)
from planner import api
from planner.roadmap import build_roadmap
from planner.seq import MaxRuntime
from schemas.mapspec import RoadmapSpec

MODES = ("none", "shortcut")
F3_TARGET = 0.5  # shortcut f3 at most this share of stop-turn-go's
CALL_TARGET_S = 0.5
ACO_BUDGET_S = 0.2  # benchmarks/paper_sizes.py's budget for the ACO inside plan()


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _ctx(base: Context, smoothing: str) -> Context:
    spec = RoadmapSpec.model_validate({"smoothing": smoothing})
    return dataclasses.replace(base, roadmap=build_roadmap(base.grid, FOOTPRINT, spec))


def run(runs: int, robots: list[int], seed: int, hybrid: bool) -> dict[str, Any]:
    base = make_context()
    ctxs = {m: _ctx(base, m) for m in MODES}
    warm_up(ctxs["shortcut"])
    warm_up(ctxs["none"])
    rows: list[dict[str, Any]] = []
    for m in robots:
        for i in range(runs):
            for mode, ctx in ctxs.items():
                sc = make_scenario(ctx, i, seed, (5, 20), robots=m)
                prep = prepare(sc.problem)  # cold leg cache, timed
                t0 = time.perf_counter()
                api.prepare(sc.problem)
                warm_s = time.perf_counter() - t0
                aco, res = run_aco(sc, prep, TABLE_ITERATIONS, seed)
                call = api.plan(sc.problem, MaxRuntime(ACO_BUDGET_S), seed)
                fm = res.metrics
                rows.append({
                    "robots": m, "scenario": i, "tasks": sc.n_tasks, "method": f"ACO {mode}",
                    "length": fm.length, "turns": fm.turns, "turning_rad": fm.turning_rad,
                    "f4": fm.f4, "completion": fm.completion_pct, "makespan": fm.makespan,
                    "legs_cold_s": prep.seconds, "legs_warm_s": warm_s,
                    "plan_call_s": call.total_seconds, "load": _load(),
                })
            if hybrid:
                sc = make_scenario(ctxs["none"], i, seed, (5, 20), robots=m)
                norm = prepare(sc.problem).norm
                hy = next(r for r in run_path_planner("Hybrid A*", sc, ctxs["none"], seed, norm)
                          if r.method == "Hybrid A*")
                rows.append({"robots": m, "scenario": i, "tasks": sc.n_tasks,
                             "method": "Hybrid A*", "length": hy.length, "turns": None,
                             "turning_rad": hy.total_turn, "f4": None,
                             "completion": hy.completion, "makespan": hy.makespan,
                             "load": _load()})
            print(f"robots={m} scenario {i + 1}/{runs} done (load {_load()})", flush=True)
    return {"runs": runs, "robots": robots, "seed": seed, "iterations": TABLE_ITERATIONS,
            "rows": rows, "summary": summarise(rows, robots)}


def _mean(rows: list[dict[str, Any]], key: str) -> float:
    return statistics.fmean(r[key] for r in rows)


def _p(rows: list[dict[str, Any]], key: str, q: float) -> float:
    vals = sorted(r[key] for r in rows)
    return vals[min(len(vals) - 1, int(q * len(vals)))]


def summarise(rows: list[dict[str, Any]], robots: list[int]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for m in robots:
        per = {}
        for method in sorted({r["method"] for r in rows if r["robots"] == m}):
            rs = [r for r in rows if r["robots"] == m and r["method"] == method]
            s: dict[str, Any] = {k: _mean(rs, k) for k in
                                 ("length", "turning_rad", "completion", "makespan")}
            if method.startswith("ACO"):
                s.update({k: _mean(rs, k) for k in ("turns", "f4")})
                s.update({"legs_cold_p95_s": _p(rs, "legs_cold_s", 0.95),
                          "legs_cold_max_s": max(r["legs_cold_s"] for r in rs),
                          "legs_warm_p95_s": _p(rs, "legs_warm_s", 0.95),
                          "plan_call_p95_s": _p(rs, "plan_call_s", 0.95),
                          "plan_call_max_s": max(r["plan_call_s"] for r in rs)})
            per[method] = s
        none, cut = per["ACO none"], per["ACO shortcut"]
        ratio = cut["turns"] / none["turns"] if none["turns"] else 0.0
        per["targets"] = {
            "f3_ratio": ratio,
            "f3_50pct_lower": "PASS" if ratio <= F3_TARGET else "MISS",
            "plan_call_le_0.5s": "PASS" if cut["plan_call_max_s"] <= CALL_TARGET_S else "MISS",
        }
        if "Hybrid A*" in per:
            per["targets"]["completion_ge_hybrid"] = (
                "PASS" if cut["completion"] >= per["Hybrid A*"]["completion"] else "MISS")
        out[str(m)] = per
    return out


def table_md(res: dict[str, Any]) -> str:
    lines = [f"Shortcut smoothing vs stop-turn-go: {res['runs']} scenarios per fleet size, "
             f"ACO {res['iterations']} iterations, seed {res['seed']}.", ""]
    for m, per in res["summary"].items():
        lines += [f"### {m} robot(s)", "",
                  "| method | f1 length m | f3 turns | turning rad | f4 rad | completion % "
                  "| makespan s | legs cold p95 s | legs warm p95 s | plan() p95 / max s |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for method, s in per.items():
            if method == "targets":
                continue
            if method.startswith("ACO"):
                lines.append(
                    f"| {method} | {s['length']:.1f} | {s['turns']:.2f} | "
                    f"{s['turning_rad']:.2f} | {s['f4']:.2f} | {s['completion']:.1f} | "
                    f"{s['makespan']:.1f} | {s['legs_cold_p95_s']:.3f} | "
                    f"{s['legs_warm_p95_s']:.3f} | {s['plan_call_p95_s']:.3f} / "
                    f"{s['plan_call_max_s']:.3f} |")
            else:
                lines.append(f"| {method} | {s['length']:.1f} | - | {s['turning_rad']:.2f} | - "
                             f"| {s['completion']:.1f} | {s['makespan']:.1f} | - | - | - |")
        t = per["targets"]
        lines += ["", f"f3 shortcut / none = {t['f3_ratio']:.2f}: "
                      f"{t['f3_50pct_lower']} (target <= {F3_TARGET:.2f}); "
                      f"plan() <= {CALL_TARGET_S} s: {t['plan_call_le_0.5s']}"
                  + (f"; completion >= Hybrid A*: {t['completion_ge_hybrid']}"
                     if "completion_ge_hybrid" in t else ""), ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10, help="scenarios per fleet size (default 10)")
    ap.add_argument("--robots", type=int, nargs="+", default=[1, 4])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--hybrid", action="store_true", help="also run Hybrid A* (slow)")
    ap.add_argument("--out", type=Path, default=Path("bench-out/smoothing"))
    args = ap.parse_args(argv)
    load0 = _load()
    t0 = time.perf_counter()
    res = run(args.runs, args.robots, args.seed, args.hybrid)
    res["load_start"], res["load_end"] = load0, _load()
    res["seconds"] = time.perf_counter() - t0
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "smoothing.json").write_text(json.dumps(res, indent=1))
    md = table_md(res) + f"\nload (1/5/15 min) at start {load0}, at end {res['load_end']}\n"
    (args.out / "smoothing.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
