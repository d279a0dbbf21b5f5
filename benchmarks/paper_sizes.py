"""The paper's sizes: ACO vs the exact optimum on the paper's warehouse (issue 3 target:
"the optimum, every time, in <= 0.2 s" for 5-20 tasks).

Setup (paper sec. III, with what the paper leaves open stated here):
- map: the built-in 20 m x 20 m warehouse at 0.1 m (WarehouseMapSpec defaults), the
  default 0.5 m 8-connected roadmap, a 0.6 x 0.4 m robot;
- robots: max speed 1.0 m/s, accel/decel 1.0 m/s^2, rotation 90 deg/s (Kinematics
  defaults), starting at the docks facing +y, ready at t = 0;
- tasks: distinct stations drawn at random (with repetition only past the number of
  stations), service time 1 s;
- windows: the paper draws windows "in [5 s, 30 s]"; taken literally (every window
  inside 0-30 s) one robot at 1 m/s cannot reach more than a handful of stations, so
  most tasks would be infeasible for every method. Instead a random tour is drawn
  (a random order split among the robots at random cut points), driven on the
  instance's own travel times, and each task gets a window of width U[5, 30] s placed
  at a random offset around that tour's arrival. Every instance is then feasible (the
  tour serves all tasks), and the optimum is what the planner must find.

For every scenario the SAME SeqInstance that `planner.plan` builds (via
`planner.api.prepare`) is solved by the ACO (`planner.seq.solve`, MaxRuntime 0.2 s)
and by the exact DP (`planner.seq.exact.solve_exact`). Reported: % of runs where the
ACO's final answer is the optimum (same tasks served, cost within 1e-9 relative), the
cost gap, the time at which the ACO found its final answer, the exact DP's time, and
the whole `plan()` call run inside the same budget (legs cached as in the dispatcher,
ACO stopped at a deadline that leaves EXPAND_MARGIN_S for the path expansion), its
wall time and whether its answer is the optimum too. Wall-clock timings on a
shared 2-core machine: noisy.

    .venv/bin/python benchmarks/paper_sizes.py [--scenarios 10] [--seeds 3] [--limit 0.2]

Writes bench-out/paper_sizes.json.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks.common import print_table, write_json  # noqa: E402
from planner.api import plan, prepare  # noqa: E402
from planner.legs import clear_cache  # noqa: E402
from planner.mapgen import generate_warehouse  # noqa: E402
from planner.problem import PlanningProblem, RobotStart, TaskRequest  # noqa: E402
from planner.roadmap import Roadmap, build_roadmap  # noqa: E402
from planner.seq import MaxRuntime, SeqInstance, solve  # noqa: E402
from planner.seq.exact import solve_exact  # noqa: E402
from schemas.config import AcoConfig, Footprint, Kinematics  # noqa: E402
from schemas.mapspec import RoadmapSpec, WarehouseMapSpec  # noqa: E402

# (tasks, robots). The exact DP handles one robot up to 16 tasks and fleets up to 12 in
# about a second here; the 20-task rows (the paper's largest) have no exact optimum and
# are compared with a reference: the best of REF_RUNS longer ACO runs (REF_LIMIT s each).
SIZES = [
    (5, 1),
    (8, 1),
    (10, 1),
    (12, 1),
    (16, 1),
    (5, 2),
    (8, 2),
    (10, 2),
    (12, 2),
    (9, 3),
    (12, 3),
    (20, 2),
    (20, 3),
]
EXACT_MAX = {1: 16, 2: 12, 3: 12}
REF_RUNS, REF_LIMIT = 2, 3.0
SERVICE_S = 1.0
WIDTH_S = (5.0, 30.0)
KIN = Kinematics()  # 1 m/s, 1 m/s^2, pi/2 rad/s


def paper_roadmap() -> Roadmap:
    grid = generate_warehouse(WarehouseMapSpec(stations_per_shelf=3))
    return build_roadmap(grid, Footprint(), RoadmapSpec())


def _tour_arrivals(inst: SeqInstance, rng: np.random.Generator) -> np.ndarray:
    """Arrival time at each task node along a random tour split among the vehicles."""
    m, tasks = inst.n_vehicles, rng.permutation(inst.tasks)
    cuts: list[int] = []
    if m > 1 and len(tasks) > 1:
        cuts = sorted(
            int(c)
            for c in rng.choice(
                np.arange(1, len(tasks)), size=min(m - 1, len(tasks) - 1), replace=False
            )
        )
    arrival = np.full(inst.n_nodes, np.nan)
    for v, chunk in enumerate(np.split(tasks, cuts)):
        t, prev = float(inst.ready[v]), int(inst.starts[v])
        for j in chunk:
            t += float(inst.travel[prev, j])
            arrival[j] = t
            t += float(inst.service[j])
            prev = int(j)
    return arrival


def scenario(rm: Roadmap, n: int, m: int, seed: int) -> PlanningProblem:
    """A seeded paper-size problem whose windows admit a tour serving every task."""
    rng = np.random.default_rng(seed)
    docks = sorted(s for s in rm.stations if s.startswith("dock"))[:m]
    shelf = sorted(s for s in rm.stations if not s.startswith("dock"))
    robots = tuple(
        RobotStart(
            f"r{i + 1}",
            float(rm.positions[rm.stations[d]][0]),
            float(rm.positions[rm.stations[d]][1]),
            math.pi / 2,
            0.0,
            KIN,
        )
        for i, d in enumerate(docks)
    )
    stations = list(rng.choice(shelf, size=n, replace=n > len(shelf)))
    loose = tuple(
        TaskRequest(f"t{k + 1}", "bench", str(s), 0.0, 1e6, SERVICE_S)
        for k, s in enumerate(stations)
    )
    draft = prepare(PlanningProblem(rm, robots, loose))
    assert draft.instance is not None
    arrival = _tour_arrivals(draft.instance, rng)
    tasks = []
    for k, t in enumerate(loose):
        a = float(arrival[m + k])
        w = float(rng.uniform(*WIDTH_S))
        u = float(rng.uniform())
        tasks.append(
            TaskRequest(
                t.task_id, t.order_id, t.station, max(0.0, a - u * w), a + (1 - u) * w, SERVICE_S
            )
        )
    return PlanningProblem(rm, robots, tuple(tasks))


# what plan() spends outside the ACO with the legs cached (expansion of the routes)
EXPAND_MARGIN_S = 0.01


class _Deadline:
    """Stop at an absolute perf_counter time: budgets the whole plan() call."""

    def __init__(self, at: float) -> None:
        self.at = at

    def __call__(self, iteration: int, elapsed: float, best: tuple[int, float]) -> bool:
        return time.perf_counter() >= self.at


def _same(a_served: int, a_cost: float, b_served: int, b_cost: float) -> bool:
    return a_served == b_served and a_cost <= b_cost + 1e-9 * max(1.0, abs(b_cost))


def run(scenarios: int, seeds: int, limit: float, sizes: list[tuple[int, int]]) -> dict[str, Any]:
    rm = paper_roadmap()
    params = AcoConfig()
    # Warm the solver (numba compiles on first use) so the first row is not charged for it.
    for m in (1, 2):
        warm = prepare(scenario(rm, 5, m, 0)).instance
        assert warm is not None
        solve(warm, MaxRuntime(0.05), 0, params)
    rows, runs = [], []
    for n, m in sizes:
        per: list[dict[str, Any]] = []
        for s in range(scenarios):
            problem = scenario(rm, n, m, seed=10_000 * n + 100 * m + s)
            clear_cache(rm)
            t0 = time.perf_counter()
            prep = prepare(problem)
            legs_s = time.perf_counter() - t0
            inst = prep.instance
            assert inst is not None and not prep.unserved, prep.unserved
            t0 = time.perf_counter()
            if n <= EXACT_MAX.get(m, 0):
                opt, reference = solve_exact(inst), "exact"
            else:
                refs = [
                    solve(inst, MaxRuntime(REF_LIMIT), 1000 + r, params).best
                    for r in range(REF_RUNS)
                ]
                opt = min(refs, key=lambda b: b.key())
                reference = f"best of {REF_RUNS} ACO x {REF_LIMIT:g} s"
            exact_s = time.perf_counter() - t0
            for seed in range(seeds):
                res = solve(inst, MaxRuntime(limit), seed, params)
                best = res.best
                t_best = res.history[-1][1] if res.history else res.seconds
                # The whole plan() call (legs from the cache, as in the dispatcher, the
                # ACO and the path expansion) inside the same budget.
                t0 = time.perf_counter()
                pr = plan(
                    problem, _Deadline(t0 + limit - EXPAND_MARGIN_S), seed=seed, params=params
                )
                plan_s = time.perf_counter() - t0
                p_served, p_cost = pr.history[-1][2:] if pr.history else (0, 0.0)
                # Gap only where the same number of tasks is served (lexicographic).
                gap = (
                    100.0 * (best.cost - opt.cost) / opt.cost
                    if best.served == opt.served and opt.cost > 0
                    else math.nan
                )
                per.append(
                    {
                        "tasks": n,
                        "robots": m,
                        "scenario": s,
                        "seed": seed,
                        "reference": reference,
                        "opt_served": opt.served,
                        "opt_cost": opt.cost,
                        "aco_served": best.served,
                        "aco_cost": best.cost,
                        "optimal": _same(best.served, best.cost, opt.served, opt.cost),
                        "gap_pct": gap,
                        "aco_t_best_s": t_best,
                        "aco_iterations": res.iterations,
                        "exact_s": exact_s,
                        "legs_s": legs_s,
                        "plan_s": plan_s,
                        "plan_optimal": _same(p_served, p_cost, opt.served, opt.cost),
                        "plan_on_time": pr.on_time,
                    }
                )
        gaps = [r["gap_pct"] for r in per if not math.isnan(r["gap_pct"])]
        rows.append(
            {
                "tasks": n,
                "robots": m,
                "runs": len(per),
                "reference": per[0]["reference"],
                "optimal_pct": 100.0 * sum(r["optimal"] for r in per) / len(per),
                "all_served_pct": 100.0 * sum(r["aco_served"] == n for r in per) / len(per),
                "mean_gap_pct": statistics.fmean(gaps) if gaps else math.nan,
                "max_gap_pct": max(gaps) if gaps else math.nan,
                "t_best_med_s": statistics.median(r["aco_t_best_s"] for r in per),
                "t_best_max_s": max(r["aco_t_best_s"] for r in per),
                "ref_med_s": statistics.median(r["exact_s"] for r in per),
                "legs_med_s": statistics.median(r["legs_s"] for r in per),
                "plan_med_s": statistics.median(r["plan_s"] for r in per),
                "plan_max_s": max(r["plan_s"] for r in per),
                "plan_optimal_pct": 100.0 * sum(r["plan_optimal"] for r in per) / len(per),
                "plan_on_time_pct": 100.0 * sum(r["plan_on_time"] for r in per) / (n * len(per)),
            }
        )
        runs.extend(per)
        print(f"  {n} tasks x {m} robots: done", file=sys.stderr)
    return {
        "setup": {
            "map": "WarehouseMapSpec(stations_per_shelf=3): 20 x 20 m, 0.1 m",
            "roadmap": "0.5 m lattice, 8-connected",
            "kinematics": KIN.model_dump(),
            "service_s": SERVICE_S,
            "window_width_s": list(WIDTH_S),
            "windows": "width U[5,30] s placed around a random feasible tour's arrival",
            "aco_stop": f"MaxRuntime({limit})",
            "scenarios": scenarios,
            "seeds": seeds,
        },
        "rows": rows,
        "runs": runs,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=int, default=10)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--limit", type=float, default=0.2, help="ACO time limit, s")
    ap.add_argument("--quick", action="store_true", help="3 scenarios x 1 seed, small sizes")
    args = ap.parse_args(argv)
    sizes = SIZES
    if args.quick:
        args.scenarios, args.seeds, sizes = 3, 1, [(5, 1), (8, 1), (8, 2)]
    out = run(args.scenarios, args.seeds, args.limit, sizes)
    print_table(
        out["rows"],
        [
            "tasks",
            "robots",
            "reference",
            "runs",
            "optimal_pct",
            "all_served_pct",
            "mean_gap_pct",
            "max_gap_pct",
            "t_best_med_s",
            "t_best_max_s",
            "ref_med_s",
            "legs_med_s",
            "plan_med_s",
            "plan_max_s",
            "plan_optimal_pct",
            "plan_on_time_pct",
        ],
    )
    path = write_json("paper_sizes", out)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
