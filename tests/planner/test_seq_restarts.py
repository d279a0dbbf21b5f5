"""Restarts that forget the restart-best: a paper-size instance with a deep local optimum."""

from __future__ import annotations

from benchmarks.paper_sizes import paper_roadmap, scenario
from planner.api import prepare
from planner.seq.aco import solve
from planner.seq.exact import solve_exact
from planner.seq.stop import MaxIterations


def test_deep_local_optimum_is_left_on_every_seed() -> None:
    """12 tasks x 2 robots (seed 120202): these seeds reach the exact optimum in 600 iterations.

    With restarts that kept the incumbent, all five stayed 2.3 % above it (both robots'
    routes swapped round) for ~1000 iterations, the 0.2 s budget (measured when the
    restarts were changed).
    """
    inst = prepare(scenario(paper_roadmap(), 12, 2, 120202)).instance
    assert inst is not None
    opt = solve_exact(inst)
    for seed in (0, 1, 10, 14, 18):
        best = solve(inst, MaxIterations(600), seed).best
        assert best.served == opt.served == 12
        assert best.cost <= opt.cost * (1 + 1e-9), (seed, best.cost, opt.cost)
