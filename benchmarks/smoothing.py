"""Smoothing modes against stop-turn-go on the paper's scenarios (issue 20, stages 1 and 2).

The same scenarios as `antfleet bench paper` (antfleet/paperbench/scenarios.py: the
paper's warehouse, robots at the docks, 5-20 tasks with windows in 5-30 s), planned by
the ACO as Table I runs it (200 iterations, 20 ants, same seed) on three roadmaps that
differ only in `[roadmap] smoothing`: "none" (the lattice, stop-turn-go), "shortcut"
(any-angle runs, still stop-turn-go) and "blend" (the shortcut's corners driven as arcs).
`--hybrid` also runs Hybrid A* on the same scenarios, twice: timed with its yaw-rate
limit alone, as Table I and stage 1 credit it, and with the lateral-acceleration limit
too, the same speed cap blended legs are driven with (planner.motion.curve_speed).

Every method is scored the same way on the path it drives (planner.metrics' corners, a
curve counting once however finely it is sampled; benchmarks/README.md says why): f1
length, f3 corners over the pi/8 threshold, the turned total, f4 (eq. 4 over consecutive
corners), the corners turned in place (stops to turn); and f4 over every path point as
stage 1 reported it. Then completion (% of tasks served in their windows), makespan,
and the cost of the leg tables (`planner.api.prepare`) from a cold leg cache and from a
warm one, and the whole `plan()` call with the ACO at the dispatcher's budget cut to
0.2 s (as benchmarks/paper_sizes.py) from a warm cache.

Targets (issue 20): blend's f3 at least 50 % lower than stop-turn-go's; blend's
completion with 4 robots at least Hybrid A*'s (both timings, same run); the whole
planning call <= 0.5 s at paper sizes. Wall times on a shared machine: the load is
printed beside them.

    python -m benchmarks.smoothing [--runs 10] [--robots 1 4] [--hybrid] [--out DIR]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import statistics
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from antfleet.paperbench.methods import MethodRun, prepare, run_aco, run_path_planner
from antfleet.paperbench.run import warm_up
from antfleet.paperbench.scenarios import (
    FOOTPRINT,
    TABLE_ITERATIONS,
    TURN_THRESHOLD,
    Context,
    make_context,
    make_scenario,
)
from planner import api
from planner.metrics import MIN_STEP, path_metrics
from planner.motion import move_shape, turning_angle
from planner.roadmap import build_roadmap
from planner.seq import MaxRuntime
from schemas.mapspec import RoadmapSpec

MODES = ("none", "shortcut", "blend")
HYBRID = (("Hybrid A*", False), ("Hybrid A* lateral", True))
F3_TARGET = 0.5  # blend's f3 at most this share of stop-turn-go's
CALL_TARGET_S = 0.5
ACO_BUDGET_S = 0.2  # benchmarks/paper_sizes.py's budget for the ACO inside plan()
TIMED = ("legs_cold_s", "legs_warm_s", "plan_call_s")


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _ctx(base: Context, smoothing: str) -> Context:
    spec = RoadmapSpec.model_validate({"smoothing": smoothing})
    return dataclasses.replace(base, roadmap=build_roadmap(base.grid, FOOTPRINT, spec))


def stops_to_turn(xy: np.ndarray, kappa: np.ndarray, threshold: float) -> int:
    """Corners the robot turns in place at (tangents that do not meet) by over `threshold`."""
    n, prev = 0, None
    for k in range(1, len(xy)):
        h0, h1, length = move_shape(xy[k - 1, 0], xy[k - 1, 1], xy[k, 0], xy[k, 1], kappa[k])
        if length <= MIN_STEP:
            continue
        if prev is not None and abs(turning_angle(h0 - prev)) > threshold:
            n += 1
        prev = h1
    return n


def path_terms(paths: Sequence[np.ndarray],
               curvatures: Sequence[np.ndarray | None]) -> dict[str, float]:
    """The same scoring for every method: its paths' corners (module docstring)."""
    f3 = f4 = turned = stops = f4_points = 0.0
    for xy, kappa in zip(paths, curvatures, strict=True):
        pts = np.ascontiguousarray(xy, dtype=float).reshape(-1, 2)
        k = np.zeros(len(pts)) if kappa is None else np.asarray(kappa, dtype=float)
        m = path_metrics(pts, TURN_THRESHOLD, curvature=k)
        f3, f4, turned = f3 + m.turns, f4 + m.f4, turned + m.turning_rad
        stops += stops_to_turn(pts, k, TURN_THRESHOLD)
        f4_points += path_metrics(pts, TURN_THRESHOLD).f4
    return {"turns": f3, "f4": f4, "turning_rad": turned, "stops": stops, "f4_points": f4_points}


def _aco_row(ctx: Context, m: int, i: int, seed: int, mode: str) -> dict[str, Any]:
    sc = make_scenario(ctx, i, seed, (5, 20), robots=m)
    prep = prepare(sc.problem)  # cold leg cache, timed
    t0 = time.perf_counter()
    api.prepare(sc.problem)
    warm_s = time.perf_counter() - t0
    _, res = run_aco(sc, prep, TABLE_ITERATIONS, seed)
    call = api.plan(sc.problem, MaxRuntime(ACO_BUDGET_S), seed)
    fm = res.metrics
    routes = [res.routes[r.robot_id] for r in sc.problem.robots]
    return {"robots": m, "scenario": i, "tasks": sc.n_tasks, "method": f"ACO {mode}",
            "length": fm.length, "completion": fm.completion_pct, "makespan": fm.makespan,
            "on_time": fm.on_time, "table_turns": fm.turns, "table_f4": fm.f4,
            **path_terms([r.xy for r in routes], [r.curvature for r in routes]),
            "legs_cold_s": prep.seconds, "legs_warm_s": warm_s,
            "plan_call_s": call.total_seconds, "load": _load()}


def _hybrid_row(run: MethodRun, m: int, i: int) -> dict[str, Any]:
    curv: list[np.ndarray | None] = list(run.curvatures) or [None] * len(run.paths)
    return {"robots": m, "scenario": i, "tasks": run.n_tasks, "method": run.method,
            "length": run.length, "completion": run.completion, "makespan": run.makespan,
            "on_time": run.served, **path_terms(run.paths, curv), "load": _load()}


def run(runs: int, robots: list[int], seed: int, hybrid: bool) -> dict[str, Any]:
    base = make_context()
    ctxs = {m: _ctx(base, m) for m in MODES}
    for ctx in ctxs.values():
        warm_up(ctx)
    rows: list[dict[str, Any]] = []
    for m in robots:
        for i in range(runs):
            for mode, ctx in ctxs.items():
                rows.append(_aco_row(ctx, m, i, seed, mode))
            if hybrid:
                sc = make_scenario(ctxs["none"], i, seed, (5, 20), robots=m)
                norm = prepare(sc.problem).norm
                for name, lateral in HYBRID:
                    hy = next(r for r in run_path_planner("Hybrid A*", sc, ctxs["none"], seed,
                                                          norm, lateral=lateral)
                              if r.method == "Hybrid A*")
                    rows.append(_hybrid_row(dataclasses.replace(hy, method=name), m, i))
            print(f"robots={m} scenario {i + 1}/{runs} done (load {_load()})", flush=True)
    return {"runs": runs, "robots": robots, "seed": seed, "iterations": TABLE_ITERATIONS,
            "rows": rows, "summary": summarise(rows, robots)}


def _mean(rows: list[dict[str, Any]], key: str) -> float:
    return statistics.fmean(r[key] for r in rows)


def summarise(rows: list[dict[str, Any]], robots: list[int]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for m in robots:
        per: dict[str, Any] = {}
        for method in sorted({r["method"] for r in rows if r["robots"] == m}):
            rs = [r for r in rows if r["robots"] == m and r["method"] == method]
            s: dict[str, Any] = {k: _mean(rs, k) for k in
                                 ("length", "turns", "f4", "turning_rad", "stops", "f4_points",
                                  "completion", "makespan")}
            if method.startswith("ACO"):
                for k in TIMED:
                    vals = [r[k] for r in rs]
                    s[f"{k}_median"], s[f"{k}_max"] = statistics.median(vals), max(vals)
            per[method] = s
        per["targets"] = _targets(per)
        per["targets"].update(_paired(rows, m))
        out[str(m)] = per
    return out


def _paired(rows: list[dict[str, Any]], m: int) -> dict[str, Any]:
    """f1 and f3 of none and blend over the scenarios both serve as many tasks on time in:
    more tasks served is more driving, and more corners."""
    by = {(r["scenario"], r["method"]): r for r in rows if r["robots"] == m}
    same = [i for i in {r["scenario"] for r in rows if r["robots"] == m}
            if by[(i, "ACO none")]["on_time"] == by[(i, "ACO blend")]["on_time"]]
    if not same:
        return {"paired_runs": 0}
    out: dict[str, Any] = {"paired_runs": len(same)}
    for mode in ("none", "blend"):
        for k in ("length", "turns", "stops"):
            out[f"paired_{mode}_{k}"] = statistics.fmean(by[(i, f"ACO {mode}")][k] for i in same)
    none_f3 = out["paired_none_turns"]
    out["paired_f3_ratio"] = out["paired_blend_turns"] / none_f3 if none_f3 else math.nan
    return out


def _targets(per: dict[str, Any]) -> dict[str, Any]:
    none, arcs = per["ACO none"], per["ACO blend"]
    ratio = arcs["turns"] / none["turns"] if none["turns"] else math.nan
    calls = max(per[f"ACO {mode}"]["plan_call_s_max"] for mode in MODES)
    t: dict[str, Any] = {
        "f3_ratio": ratio,
        "f3_50pct_lower": "PASS" if ratio <= F3_TARGET else "MISS",
        "plan_call_max_s": calls,
        "plan_call_le_0.5s": "PASS" if arcs["plan_call_s_max"] <= CALL_TARGET_S else "MISS",
    }
    for name, _ in HYBRID:
        if name in per:
            t[f"completion_ge_{name}"] = (
                "PASS" if arcs["completion"] >= per[name]["completion"] else "MISS")
    return t


def table_md(res: dict[str, Any]) -> str:
    lines = [f"Smoothing modes: {res['runs']} scenarios per fleet size, ACO "
             f"{res['iterations']} iterations, seed {res['seed']}.", ""]
    for m, per in res["summary"].items():
        lines += [f"### {m} robot(s)", "",
                  "| method | f1 m | f3 corners | stops to turn | turning rad | f4 rad "
                  "| f4 every point rad | completion % | makespan s | legs cold median / max s "
                  "| legs warm median s | plan() median / max s |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for method, s in per.items():
            if method == "targets":
                continue
            head = (f"| {method} | {s['length']:.1f} | {s['turns']:.2f} | {s['stops']:.2f} | "
                    f"{s['turning_rad']:.2f} | {s['f4']:.2f} | {s['f4_points']:.2f} | "
                    f"{s['completion']:.1f} | {s['makespan']:.1f} |")
            if method.startswith("ACO"):
                lines.append(
                    head + f" {s['legs_cold_s_median']:.3f} / {s['legs_cold_s_max']:.3f} | "
                    f"{s['legs_warm_s_median']:.3f} | {s['plan_call_s_median']:.3f} / "
                    f"{s['plan_call_s_max']:.3f} |")
            else:
                lines.append(head + " - | - | - |")
        t = per["targets"]
        hy = "; ".join(f"completion >= {name}: {t[f'completion_ge_{name}']}"
                       for name, _ in HYBRID if f"completion_ge_{name}" in t)
        lines += ["", f"f3 blend / none = {t['f3_ratio']:.2f}: {t['f3_50pct_lower']} "
                      f"(target <= {F3_TARGET:.2f}); blend plan() <= {CALL_TARGET_S} s: "
                      f"{t['plan_call_le_0.5s']}" + (f"; {hy}" if hy else "")]
        if t.get("paired_runs"):
            lines.append(
                f"On the {t['paired_runs']} scenarios none and blend serve as many tasks on "
                f"time in: f1 {t['paired_none_length']:.1f} -> {t['paired_blend_length']:.1f} "
                f"m, f3 {t['paired_none_turns']:.2f} -> {t['paired_blend_turns']:.2f} "
                f"(ratio {t['paired_f3_ratio']:.2f}), stops to turn "
                f"{t['paired_none_stops']:.2f} -> {t['paired_blend_stops']:.2f}.")
        lines.append("")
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
