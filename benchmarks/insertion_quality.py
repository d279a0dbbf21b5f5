"""What insertion-first costs in plan quality: a quick run's plan against an offline ACO.

Issue 17 places a new order by insertion into the current plans (`plan(...,
insert_only=True)`, what the dispatcher's quick run does) and leaves the ACO to
improve it later. Each snapshot here is a fleet on the paper map with open tasks:
the current plans are a full dispatcher-sized ACO run (0.5 s) over all but the
newest `--new` tasks, and then

- `insert`: those plans, the new tasks inserted into any robot's;
- `near`: the same, into the robots near the new tasks only, the others' plans as they
  were (the dispatcher's quick run, `dispatcher.quick`); a new task none of them can
  take stays unserved;
- `full`: the full run that follows it in the dispatcher (0.5 s of ACO from the
  inserted plans, replacing them only for a gain above `switch_gain`);
- `offline`: an ACO from scratch with `--offline` s (10 s by default),

on the same problem. Reported per snapshot: tasks served and the objective F of
eq. (8) (lower is better), and the gaps of `insert` and `full` over `offline` in % of
F at equal tasks served (`near` at fewer served has no gap: counted apart); plus the
insertion's wall time.

    python -m benchmarks.insertion_quality [--robots 20,50] [--tasks 60,200]
        [--snapshots 3] [--new 1] [--offline 10]
"""

from __future__ import annotations

import argparse
import math
import random
import statistics
import time
from typing import Any

MAX_GAP_NOTE = 5.0  # % of F: a gap above this is called out in the summary


def snapshot(roadmap: Any, robots: int, tasks: int, new: int, seed: int,
             offline_s: float) -> dict[str, Any]:
    from benchmarks.fleet_load import spread_starts
    from planner.api import plan
    from planner.problem import PlanningProblem, RobotStart, TaskRequest
    from planner.seq.stop import FirstOf, MaxRuntime, NoImprovement
    from schemas.config import AcoConfig

    rng = random.Random(seed)
    stations = sorted(roadmap.stations)
    rs = tuple(RobotStart(f"r{i}", x + rng.uniform(-0.1, 0.1), y + rng.uniform(-0.1, 0.1),
                          rng.uniform(-math.pi, math.pi))
               for i, (x, y) in enumerate(spread_starts(roadmap, robots)))
    ts = tuple(TaskRequest(f"t{j}", f"o{j}", rng.choice(stations), 0.0, 3600.0, 2.0)
               for j in range(tasks))
    aco = AcoConfig()
    before = plan(PlanningProblem(roadmap, rs, ts[:tasks - new]),
                  FirstOf(MaxRuntime(aco.time_limit_s), NoImprovement(aco.no_improvement)),
                  seed=seed, params=aco)
    problem = PlanningProblem(roadmap, rs, ts)
    t0 = time.perf_counter()
    quick = plan(problem, MaxRuntime(0.0), seed=seed, params=aco,
                 warm_start=before.assignment(), insert_only=True)
    quick_s = time.perf_counter() - t0
    near, movers = near_insert(roadmap, problem, before.assignment(), seed)
    full = plan(problem, FirstOf(MaxRuntime(aco.time_limit_s), NoImprovement(aco.no_improvement)),
                seed=seed, params=aco, warm_start=quick.assignment())
    offline = plan(problem, MaxRuntime(offline_s), seed=seed,
                   params=aco.model_copy(update={"no_improvement": 1_000_000}))
    def gap(r: Any) -> float:
        if r.served != offline.served or not offline.objective:
            return math.nan
        return 100.0 * (r.objective - offline.objective) / abs(offline.objective)

    return {"robots": robots, "tasks": tasks, "new": new, "seed": seed,
            "insert_served": quick.served, "offline_served": offline.served,
            "near_robots": movers, "near_served": near.served, "near_F": near.objective,
            "near_gap_pct": gap(near),
            "insert_F": quick.objective, "full_F": full.objective,
            "offline_F": offline.objective, "gap_pct": gap(quick), "full_gap_pct": gap(full),
            "insert_s": quick_s, "offline_iterations": offline.iterations}


def near_insert(roadmap: Any, problem: Any, assignment: dict[str, list[str]], seed: int
                ) -> tuple[Any, int]:
    """The dispatcher's quick run as it is: insertion into the robots near the new tasks
    only (`dispatcher.quick.quick_movers`), the others' sequences as they were. Returns
    the whole fleet's plan (the new tasks a near robot could not take stay unserved)
    and how many robots were planned."""
    from dispatcher.quick import quick_movers
    from dispatcher.scheduler import OpenTask, RobotView
    from planner.api import plan
    from planner.problem import PlanningProblem
    from planner.seq.stop import MaxRuntime
    from schemas.config import AcoConfig, Footprint, Kinematics
    from schemas.orders import TimeWindow
    from schemas.robot import Pose2D

    owner = {tid: rid for rid, tids in assignment.items() for tid in tids}
    views = [RobotView(r.robot_id, Kinematics(), Footprint(), Pose2D(x=r.x, y=r.y, theta=r.theta))
             for r in problem.robots]
    tasks = [OpenTask(t.order_id, t.task_id, t.station,
                      TimeWindow(earliest=t.earliest, latest=t.latest), t.service_time,
                      owner.get(t.task_id)) for t in problem.tasks]
    movers = quick_movers(views, tasks, lambda s: tuple(roadmap.positions[roadmap.stations[s]]))
    assert movers is not None  # there are new tasks
    sub = PlanningProblem(roadmap, tuple(r for r in problem.robots if r.robot_id in movers),
                          tuple(t for t in problem.tasks
                                if owner.get(t.task_id, next(iter(movers))) in movers))
    aco = AcoConfig()
    placed = plan(sub, MaxRuntime(0.0), seed=seed, params=aco, insert_only=True,
                  warm_start={rid: assignment.get(rid, []) for rid in movers}).assignment()
    whole = {**assignment, **placed}
    left = {t.task_id for t in problem.tasks} - {tid for tids in whole.values() for tid in tids}
    # The whole fleet, evaluated as it stands: what the near robots left out stays out.
    kept = PlanningProblem(roadmap, problem.robots,
                           tuple(t for t in problem.tasks if t.task_id not in left))
    return plan(kept, MaxRuntime(0.0), seed=seed, params=aco, warm_start=whole,
                insert_only=True), len(movers)


def main(argv: list[str] | None = None) -> int:
    from benchmarks.common import print_table, write_json
    from benchmarks.fleet_load import paper_roadmap
    from dispatcher.scheduler import warm_up
    from schemas.config import Footprint, Kinematics

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", default="20,50")
    ap.add_argument("--tasks", default="60,200")
    ap.add_argument("--snapshots", type=int, default=3, help="seeds per size")
    ap.add_argument("--new", type=int, default=1, help="tasks inserted per snapshot")
    ap.add_argument("--offline", type=float, default=10.0, help="offline ACO seconds")
    args = ap.parse_args(argv)
    roadmap = paper_roadmap()
    print("insertion quality: warming up the planner", flush=True)
    warm_up(roadmap, Kinematics(), Footprint())
    rows = []
    for m in (int(v) for v in args.robots.split(",")):
        for n in (int(v) for v in args.tasks.split(",")):
            for seed in range(args.snapshots):
                print(f"  {m} robots, {n} tasks, seed {seed}: offline ACO {args.offline:g} s",
                      flush=True)
                rows.append(snapshot(roadmap, m, n, args.new, seed, args.offline))
                r = rows[-1]
                print(f"    insert F {r['insert_F']:.4f} ({r['insert_served']} served, "
                      f"{1000 * r['insert_s']:.0f} ms), full F {r['full_F']:.4f}, offline F "
                      f"{r['offline_F']:.4f} ({r['offline_served']} served): gaps "
                      f"{r['gap_pct']:.2f} / {r['full_gap_pct']:.2f} %", flush=True)
    print_table(rows, ["robots", "tasks", "new", "seed", "insert_served", "offline_served",
                       "insert_F", "full_F", "offline_F", "gap_pct", "full_gap_pct",
                       "near_robots", "near_served", "near_gap_pct", "insert_s"])
    summary: dict[str, Any] = {"snapshots": len(rows)}
    for key in ("gap_pct", "near_gap_pct", "full_gap_pct"):
        gaps = [r[key] for r in rows if not math.isnan(r[key])]
        summary[key] = {"same_served": len(gaps),
                        "mean": statistics.mean(gaps) if gaps else math.nan,
                        "max": max(gaps, default=math.nan),
                        f"over_{MAX_GAP_NOTE:g}": sum(g > MAX_GAP_NOTE for g in gaps)}
        g = summary[key]
        what = {"gap_pct": "insertion into every robot",
                "near_gap_pct": "insertion into the robots near the new tasks (the quick run)",
                "full_gap_pct": "insertion, then the full run"}[key]
        print(f"{what} against "
              f"a {args.offline:g} s offline ACO: mean gap {g['mean']:.2f} %, worst "
              f"{g['max']:.2f} % over {g['same_served']} of {len(rows)} snapshots with equal "
              f"tasks served")
    write_json("insertion_quality", {"offline_s": args.offline, "new": args.new,
                                     "rows": rows, "summary": summary})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
