"""Bit-for-bit equality check of the sequencing core (issue 18, item 1).

Seeded `planner.seq.solve` runs at a fixed `MaxIterations` on the paper sizes (built
as `benchmarks/paper_sizes.py` builds them, through `planner.api.prepare`), Dumas
n40 / n100 TSPTW and Solomon R101 cut to 50 customers. For each run it records the
routes, the tasks served, the objective as `float.hex()` (exact), the iterations and
the iterations per second. A restructure of the core must leave everything but the
speed identical.

    python -m benchmarks.seq_identity --record benchmarks/seq_identity.json
    python -m benchmarks.seq_identity --check benchmarks/seq_identity.json

`--check` prints one row per instance (identical or not, it/s recorded and now) and
exits 1 on any difference. Instances from ../shared/benchmarks are skipped, with a
note, when that folder is absent. Iterations per second are wall clock on a shared
machine: compare runs made back to back.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

from planner.seq import MaxIterations, SeqInstance, solve, warm_up

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared" / "benchmarks"

# (tasks, robots, scenario seed); the solver seeds are SEEDS for each.
PAPER = [(5, 1, 0), (10, 1, 1), (16, 1, 2), (8, 4, 3), (12, 2, 4), (20, 4, 5)]
SEEDS = (0, 1)
PAPER_ITERS = 1500
TSPTW = [("Dumas/n40w40.001", 600), ("Dumas/n100w40.001", 200)]
SOLOMON = [("R101", 50, 300)]

Case = tuple[str, Callable[[], SeqInstance], int, int]


def _one_robot(inst: SeqInstance) -> SeqInstance:
    """The same tasks for the first robot alone: some go unserved (repair, replace)."""
    return replace(inst, starts=inst.starts[:1], ready=inst.ready[:1], ends=inst.ends[:1])


def _paper_cases() -> Iterator[Case]:
    from benchmarks.paper_sizes import paper_roadmap, scenario
    from planner.api import prepare

    rm = paper_roadmap()
    for n, m, s in PAPER:

        def build(n: int = n, m: int = m, s: int = s) -> SeqInstance:
            inst = prepare(scenario(rm, n, m, seed=s)).instance
            assert inst is not None
            return inst

        for seed in SEEDS:
            yield f"paper n{n} m{m} s{s} seed{seed}", build, seed, PAPER_ITERS
    n, m, s = PAPER[-1]
    yield f"paper n{n} m{m}->1 s{s}", lambda: _one_robot(build(n, m, s)), 0, PAPER_ITERS


def _shared_cases() -> Iterator[Case]:
    from planner import solomon, tsptw

    for name, iters in TSPTW:
        path = SHARED / "tsptw" / "instances" / f"{name}.txt"
        if not path.exists():
            print(f"  skipped {name}: {path} not found", flush=True)
            continue

        def tsp(path: Path = path) -> SeqInstance:
            return tsptw.to_seq(tsptw.read_tsptw(path))

        yield name, tsp, 0, iters
    for name, customers, iters in SOLOMON:
        path = SHARED / "vrptw" / "solomon" / f"{name}.txt"
        if not path.exists():
            print(f"  skipped {name}: {path} not found", flush=True)
            continue

        def build(path: Path = path, customers: int = customers) -> SeqInstance:
            return solomon.to_seq(solomon.read_solomon(path, customers))

        yield f"{name}.{customers}", build, 0, iters
        yield f"{name}.{customers} warm", build, 0, -iters // 3
        yield f"{name}.{customers} insert", build, 0, 0


def _warm_start(inst: SeqInstance) -> list[list[int]]:
    """Tasks dealt to the vehicles in index order: partly infeasible, cut by the solver."""
    m, tasks = inst.n_vehicles, [int(t) for t in inst.tasks]
    return [tasks[v::m] for v in range(m)]


def run_case(build: Callable[[], SeqInstance], seed: int, iters: int) -> dict[str, Any]:
    """`iters` < 0: that many iterations from a warm start; 0: insertion only."""
    inst = build()
    if iters > 0:
        res = solve(inst, MaxIterations(iters), seed)
    else:
        res = solve(inst, MaxIterations(-iters), seed, warm_start=_warm_start(inst),
                    insert_only=iters == 0)
    return {
        "routes": [list(r) for r in res.best.routes],
        "served": res.best.served,
        "cost": float(res.best.cost).hex(),
        "history": [[i, s, float(c).hex()] for i, _, s, c in res.history],
        "iterations": res.iterations,
        "it_per_s": res.iterations / max(res.seconds, 1e-9),
    }


def run_all() -> dict[str, dict[str, Any]]:
    t0 = time.perf_counter()
    print("warming the numba cache (about 90 s when cold)...", flush=True)
    warm_up()
    print(f"  warm after {time.perf_counter() - t0:.1f} s", flush=True)
    out: dict[str, dict[str, Any]] = {}
    for name, build, seed, iters in [*_paper_cases(), *_shared_cases()]:
        rec = run_case(build, seed, iters)
        out[name] = rec
        print(f"  {name:32s} served {rec['served']:3d} cost {float.fromhex(rec['cost']):12.4f}"
              f" {rec['it_per_s']:8.1f} it/s", flush=True)
    return out


def _same(a: dict[str, Any], b: dict[str, Any]) -> bool:
    keys = ("routes", "served", "cost", "history", "iterations")
    return all(a[k] == b[k] for k in keys)


def check(path: Path) -> int:
    ref = json.loads(path.read_text())
    now = run_all()
    bad = 0
    print(f"\n{'instance':32s} {'identical':9s} {'it/s rec':>9s} {'it/s now':>9s}")
    for name, want in ref.items():
        got = now.get(name)
        if got is None:
            print(f"{name:32s} {'skipped':9s} {want['it_per_s']:9.1f} {'-':>9s}")
            continue
        same = _same(want, got)
        bad += not same
        print(f"{name:32s} {'yes' if same else 'NO':9s} {want['it_per_s']:9.1f}"
              f" {got['it_per_s']:9.1f}")
    rec = sum(w["it_per_s"] for n, w in ref.items() if n in now)
    cur = sum(g["it_per_s"] for n, g in now.items() if n in ref)
    print(f"{'sum of it/s':32s} {'':9s} {rec:9.1f} {cur:9.1f}")
    print("all identical" if not bad else f"{bad} instance(s) differ")
    return 1 if bad else 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--record", type=Path, help="write the runs to this JSON file")
    g.add_argument("--check", type=Path, help="compare the runs with this JSON file")
    args = ap.parse_args(argv)
    if args.check is not None:
        return check(args.check)
    args.record.write_text(json.dumps(run_all(), indent=1) + "\n")
    print(f"wrote {args.record}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
