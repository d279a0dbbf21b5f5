"""Figs. 1-2: one scenario's paths, and the incumbent's convergence per method."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from antfleet.paperbench.methods import Prepared, aco_evaluations, prepare
from antfleet.paperbench.scenarios import N_ANTS, Context, MethodRun, Scenario
from planner import api
from planner.baselines import (
    solve_ga,
    solve_pso,
)
from planner.seq import MaxIterations
from schemas.config import AcoConfig


def fig1(ctx: Context, sc: Scenario, run: MethodRun, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g = ctx.grid
    fig, ax = plt.subplots(figsize=(7, 7))
    ax.imshow(
        g.occupied,
        origin="lower",
        cmap="Greys",
        extent=(g.origin[0], g.origin[0] + g.width_m, g.origin[1], g.origin[1] + g.height_m),
    )
    colors = ["tab:blue", "tab:orange", "tab:purple", "tab:cyan", "tab:olive", "tab:brown"]
    for k, (r, p) in enumerate(zip(sc.problem.robots, run.paths, strict=True)):
        col = colors[k % len(colors)]
        ax.plot(p[:, 0], p[:, 1], "-", color=col, lw=2, label=f"ACO path {r.robot_id}")
        ax.plot([r.x], [r.y], "s", color=col, ms=10)
    outc = {o.task_id: o for o in run.outcomes}
    stacked: dict[tuple[float, float], int] = {}  # tasks at one station: labels one above another
    for t, (x, y) in zip(sc.problem.tasks, sc.points, strict=True):
        level = stacked.get((x, y), 0)
        stacked[(x, y)] = level + 1
        o = outc[t.task_id]
        ok = o.on_time
        ax.plot([x], [y], "o", color="tab:red" if ok else "0.6", ms=8)
        lab = f"{t.task_id} [{t.earliest:.0f},{t.latest:.0f}]"
        if o.arrival is not None:
            lab += f" @{o.arrival:.1f}"
        ax.annotate(lab, (x, y), fontsize=6, xytext=(3, 3 + 7 * level), textcoords="offset points")
    ax.set_title(
        f"ACO trajectory, scenario {sc.index}: {sc.n_tasks} tasks, "
        f"{run.served} served in window (red), length {run.length:.1f} m"
    )
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def route_length(prep: Prepared, routes: Sequence[Sequence[int]]) -> float:
    """Path length of instance routes on the roadmap (sum of the leg lengths)."""
    tab = prep.api.tables
    L = next(iter(tab.by_kin.values())).length
    m = tab.m
    total = 0.0
    for v, r in enumerate(routes):
        prev = v  # leg-table endpoint: robots 0..m-1, then problem task k at m + k
        for j in r:
            here = m + prep.api.task_index[j - m]
            total += float(L[prev, here])
            prev = here
    return total


Curve = list[tuple[int, int, float]]


def convergence(sc: Scenario, iterations: int, seed: int) -> dict[str, Curve]:
    """(evaluations so far, served, path length) of the incumbent after each iteration."""
    prep = prepare(sc.problem)
    assert prep.inst is not None
    inst = prep.inst
    curves: dict[str, list[tuple[int, int, float]]] = {"ACO": [], "GA": [], "PSO": []}

    def on_aco(info: Any) -> None:
        curves["ACO"].append(
            (
                aco_evaluations(info.iteration),
                info.best.served,
                route_length(prep, info.best.routes),
            )
        )

    api.plan(
        sc.problem,
        MaxIterations(iterations),
        seed,
        AcoConfig(n_ants=N_ANTS, max_iterations=iterations),
        on_iteration=on_aco,
    )
    budget = aco_evaluations(iterations)
    for name, fn, k in (("GA", solve_ga, 1), ("PSO", solve_pso, 2)):
        res = fn(inst, budget, np.random.default_rng([seed, k]))
        curves[name] = [
            (h.evaluations, -h.key[0], route_length(prep, h.routes)) for h in res.history
        ]
    return curves


def fig2(curves: dict[str, list[tuple[int, int, float]]], n_tasks: int, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for name, pts in curves.items():
        if not pts:
            continue
        it = [p[0] / N_ANTS for p in pts]
        a1.step(it, [p[1] for p in pts], where="post", label=name)
        a2.step(it, [p[2] for p in pts], where="post", label=name)
    # Log x: with 20 solutions per iteration most of the progress happens early.
    a2.set_xscale("log")
    a1.set_ylabel(f"tasks served in window (of {n_tasks})")
    a2.set_ylabel("path length of the best solution (m)")
    a2.set_xlabel(
        f"iteration = {N_ANTS} evaluated solutions (ACO: one colony of "
        f"{N_ANTS} ants; GA/PSO: evaluations / {N_ANTS})"
    )
    a1.legend()
    a1.set_title("Incumbent per iteration (best = most served, then least F)")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
