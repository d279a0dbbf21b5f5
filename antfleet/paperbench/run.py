"""The whole experiment: scenarios, methods, tables, figures (`antfleet bench paper`)."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from antfleet.paperbench.figures import convergence, fig1, fig2
from antfleet.paperbench.methods import aco_evaluations, run_scenario
from antfleet.paperbench.scenarios import (
    EXACT_MAX,
    EXACT_MAX_FLEET,
    FIG2_ITERATIONS,
    FOOTPRINT,
    KIN,
    MIN_WIDTH,
    N_ANTS,
    SERVICE,
    TABLE_ITERATIONS,
    WINDOW,
    Context,
    MethodRun,
    Scenario,
    make_context,
    make_scenario,
)
from antfleet.paperbench.stats import summarise
from antfleet.paperbench.tables import table1_md, table2_md, write_csv
from planner import api
from planner.seq import MaxIterations
from schemas.config import AcoConfig, Kinematics


def warm_up(ctx: Context) -> None:
    """Compile the ACO's numba kernels before anything is timed."""
    sc = make_scenario(ctx, 10_000, 0, (5, 5))
    api.plan(sc.problem, MaxIterations(2), 0, AcoConfig(n_ants=2))


def run_benchmark(
    out: Path,
    runs: int = 50,
    tasks: tuple[int, int] = (5, 20),
    seed: int = 0,
    iterations: int = TABLE_ITERATIONS,
    fig2_iterations: int = FIG2_ITERATIONS,
    exact_max: int | None = None,
    kin: Kinematics = KIN,
    robots: int = 1,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run the whole benchmark and write the tables and figures into `out`."""
    out.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda s: None)
    ctx = make_context()
    warm_up(ctx)
    all_runs: list[MethodRun] = []
    if exact_max is None:
        # The DP combines per-vehicle subsets; with several robots it explodes sooner.
        exact_max = EXACT_MAX if robots == 1 else EXACT_MAX_FLEET
    scenarios = [make_scenario(ctx, i, seed, tasks, kin, robots) for i in range(runs)]
    (out / "setup.txt").write_text(
        f"runs={runs} tasks={tasks[0]}-{tasks[1]} robots={robots} seed={seed} "
        f"iterations={iterations} exact_max={exact_max} "
        f"ants={N_ANTS} evaluations/run={aco_evaluations(iterations)} "
        f"fig2_iterations={fig2_iterations}\n"
        f"max_speed={kin.max_speed} m/s accel={kin.max_accel} decel={kin.max_decel} m/s^2 "
        f"rotation_rate={kin.rotation_rate:.4f} rad/s footprint={FOOTPRINT.length}x"
        f"{FOOTPRINT.width} m\nwindows: sorted pair of U[{WINDOW[0]:g}, {WINDOW[1]:g}] s, "
        f"width >= {MIN_WIDTH:g} s; service {SERVICE:g} s\n"
    )
    t0 = time.perf_counter()
    fig1_pick: tuple[Scenario, MethodRun] | None = None
    for i, sc in enumerate(scenarios):
        rs = run_scenario(ctx, sc, seed, iterations, exact_max)
        all_runs += rs
        aco = next(r for r in rs if r.method == "ACO")
        if fig1_pick is None or sc.n_tasks > fig1_pick[0].n_tasks:
            fig1_pick = (sc, aco)
        el = time.perf_counter() - t0
        say(
            f"[{'#' * int(30 * (i + 1) / runs):<30}] {i + 1}/{runs} runs "
            f"(n={sc.n_tasks}, {el:.0f} s elapsed, ~{el / (i + 1) * (runs - i - 1):.0f} s left)"
        )
    t1, t2 = summarise(all_runs)
    write_csv(out / "table1.csv", t1)
    write_csv(out / "table2.csv", t2)
    (out / "table1.md").write_text(table1_md(t1))
    (out / "table2.md").write_text(table2_md(t2))
    write_csv(
        out / "runs.csv",
        [{k: v for k, v in r.__dict__.items() if k not in ("path", "outcomes")} for r in all_runs],
    )
    assert fig1_pick is not None
    fig1(ctx, fig1_pick[0], fig1_pick[1], out / "fig1.png")
    say(f"fig2: ACO, GA, PSO for {fig2_iterations} iterations on a {tasks[1]}-task scenario")
    sc2 = make_scenario(ctx, 20_000, seed, (tasks[1], tasks[1]), kin, robots)
    curves = convergence(sc2, fig2_iterations, seed)
    fig2(curves, sc2.n_tasks, out / "fig2.png")
    return {"table1": t1, "table2": t2, "runs": all_runs, "seconds": time.perf_counter() - t0}


def main(argv: Sequence[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=50)
    p.add_argument("--tasks", default="5-20")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="bench-paper")
    p.add_argument("--iterations", type=int, default=TABLE_ITERATIONS)
    p.add_argument("--fig2-iterations", type=int, default=FIG2_ITERATIONS)
    p.add_argument("--max-speed", type=float, default=KIN.max_speed)
    p.add_argument("--rotation-rate", type=float, default=KIN.rotation_rate)
    p.add_argument("--robots", type=int, default=1)
    a = p.parse_args(argv)
    lo, hi = parse_range(a.tasks)
    res = run_benchmark(
        Path(a.out),
        a.runs,
        (lo, hi),
        a.seed,
        a.iterations,
        a.fig2_iterations,
        kin=kinematics(a.max_speed, a.rotation_rate),
        robots=a.robots,
        progress=lambda s: print(s, file=sys.stderr),
    )
    print(table1_md(res["table1"]))
    print(table2_md(res["table2"]))
    return 0


def kinematics(max_speed: float, rotation_rate: float) -> Kinematics:
    """The robot: `max_speed` m/s reached in one second (accel = decel = max_speed)."""
    return Kinematics(
        max_speed=max_speed, max_accel=max_speed, max_decel=max_speed, rotation_rate=rotation_rate
    )


def parse_range(text: str) -> tuple[int, int]:
    """'5-20' -> (5, 20); '8' -> (8, 8)."""
    parts = text.split("-")
    try:
        lo, hi = (int(parts[0]), int(parts[-1])) if len(parts) in (1, 2) else (0, -1)
    except ValueError:
        raise ValueError(f"--tasks: expected N or LO-HI, got {text!r}") from None
    if not 1 <= lo <= hi:
        raise ValueError(f"--tasks: expected 1 <= LO <= HI, got {text!r}")
    return lo, hi


__all__ = ["kinematics", "main", "parse_range", "run_benchmark", "warm_up"]
