"""The instance as the compiled kernels see it: one named tuple of flat arrays.

Built by `planner.seq.entry` from borrowed views (`planner.seq.borrow`), and read
by kernels compiled without reference counting (``_nrt=False``), so passing it
costs no reference counts at all (see `planner.seq.borrow` for the measurements).
"""

from __future__ import annotations

from collections import namedtuple
from typing import Any

import numpy as np

FIELDS = (
    "T",  # (n+1, n+1) travel time
    "C",  # (n+1, n+1) arc cost
    "E",  # (n+1,) window open
    "L",  # (n+1,) window close
    "S",  # (n+1,) service time
    "Q",  # (n+1,) demand
    "cap",  # vehicle capacity (BIG without demands)
    "starts",  # (m,) start node
    "x0",  # (m,) departure time: max(ready, earliest[start])
    "ready",  # (m,) time each vehicle is at its start
    "ends2",  # (m,) end node, the dummy node n for open routes
    "trivial",  # (m,) an empty route costs nothing and completes at ready
    "mw",  # makespan weight of the objective
    "tasks",  # task nodes
    "N",  # (n+1, 5) each node's own segment: E, L, S, 0, Q (a `Seg` row)
)


_namedtuple: Any = namedtuple  # fields from FIELDS: typed by numba, not mypy
# Nodes 0..n-1 plus a dummy node n that open routes end at (zero travel and cost
# into it); built by `planner.seq.entry` from `planner.seq._data.Packed.arrays()`.
Data = _namedtuple("Data", FIELDS)

__all__ = ["Data", "FIELDS", "np"]
