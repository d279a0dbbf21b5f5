"""The ants' window look-ahead: a paper-size instance that strands a task without it."""

from __future__ import annotations

from benchmarks.paper_sizes import paper_roadmap, scenario
from planner.api import prepare
from planner.seq.aco import solve
from planner.seq.stop import MaxIterations


def test_tight_windows_are_all_served_on_every_seed() -> None:
    """12 tasks x 2 robots (seed 120206): every seed serves all 12 within 150 iterations.

    Without the look-ahead four of these five seeds stopped at 11 (measured when it
    was added); the exact optimum serves 12.
    """
    inst = prepare(scenario(paper_roadmap(), 12, 2, 120206)).instance
    assert inst is not None
    served = [solve(inst, MaxIterations(150), seed).best.served for seed in range(5)]
    assert served == [12] * 5
