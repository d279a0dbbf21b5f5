"""The instance as the compiled kernels see it: one struct of flat arrays.

A numba StructRef rather than a named tuple: passing a tuple to a function
reference-counts each of its arrays, which on multi-vehicle instances (many
short calls) cost the local search several times its own work; a struct is one
reference, whatever it holds.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba.core import types
from numba.experimental import structref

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


@structref.register
class DataType(types.StructRef):
    def preprocess_fields(self, fields: Any) -> Any:
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class Data(structref.StructRefProxy):
    """Nodes 0..n-1 plus a dummy node n that open routes end at (zero travel and cost
    into it); built by `planner.seq.entry` from `planner.seq._data.Packed.arrays()`."""

    def __new__(cls, *fields: Any) -> Data:
        return structref.StructRefProxy.__new__(cls, *fields)  # type: ignore[no-any-return]


structref.define_proxy(Data, DataType, list(FIELDS))

__all__ = ["Data", "DataType", "FIELDS", "np"]
