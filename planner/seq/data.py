"""The instance as the compiled kernels see it: one named tuple of flat arrays.

Built by `planner.seq.entry` from borrowed views (`planner.seq.borrow`), and read
by kernels compiled without reference counting (``_nrt=False``), so passing it
costs no reference counts at all (see `planner.seq.borrow` for the measurements).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Data(NamedTuple):
    """Nodes 0..n-1 plus a dummy node n that open routes end at (zero travel and cost
    into it); built by `planner.seq.entry` from `planner.seq._data.Packed.arrays()`.
    Typed for mypy; numba types it from its values."""

    T: np.ndarray  # (n+1, n+1) travel time
    C: np.ndarray  # (n+1, n+1) arc cost
    E: np.ndarray  # (n+1,) window open
    L: np.ndarray  # (n+1,) window close
    S: np.ndarray  # (n+1,) service time
    Q: np.ndarray  # (n+1,) demand
    cap: float  # vehicle capacity (BIG without demands)
    starts: np.ndarray  # (m,) start node
    x0: np.ndarray  # (m,) departure time: max(ready, earliest[start])
    ready: np.ndarray  # (m,) time each vehicle is at its start
    ends2: np.ndarray  # (m,) end node, the dummy node n for open routes
    trivial: np.ndarray  # (m,) an empty route costs nothing and completes at ready
    mw: float  # makespan weight of the objective
    tasks: np.ndarray  # task nodes
    N: np.ndarray  # (n+1, 5) each node's own segment: E, L, S, 0, Q (a `Seg` row)


__all__ = ["Data"]
