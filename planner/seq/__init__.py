"""Sequencing core: multi-vehicle task sequencing under hard time windows (ACO + local search)."""

from planner.jit import drop_stale_kernels
from planner.seq.aco import IterationInfo, SeqResult, solve, warm_up
from planner.seq.evaluate import (
    Evaluation,
    check_solution,
    evaluate,
    to_solution,
    unserved_reasons,
)
from planner.seq.instance import SeqInstance, SeqSolution
from planner.seq.stop import (
    FirstOf,
    MaxIterations,
    MaxRuntime,
    NoImprovement,
    StopFlag,
    StoppingRule,
    StopWhen,
)

drop_stale_kernels()  # importing compiles nothing; before any kernel loads (see planner.jit)

__all__ = [
    "SeqInstance",
    "SeqSolution",
    "SeqResult",
    "IterationInfo",
    "solve",
    "warm_up",
    "Evaluation",
    "evaluate",
    "check_solution",
    "to_solution",
    "unserved_reasons",
    "MaxRuntime",
    "MaxIterations",
    "NoImprovement",
    "FirstOf",
    "StopWhen",
    "StopFlag",
    "StoppingRule",
]
