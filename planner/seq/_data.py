"""Packing a SeqInstance into the flat arrays the compiled kernels take."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.seq.instance import SeqInstance
from planner.seq.segments import BIG


@dataclass(frozen=True)
class Packed:
    T: np.ndarray
    C: np.ndarray
    E: np.ndarray
    L: np.ndarray
    S: np.ndarray
    Q: np.ndarray
    cap: float
    starts: np.ndarray
    x0: np.ndarray  # time each vehicle leaves... is at its start: max(ready, earliest[start])
    ready: np.ndarray
    ends2: np.ndarray  # end node, the dummy node n for open routes
    trivial: np.ndarray  # (m,) an empty route costs nothing and completes at ready
    mw: float
    tasks: np.ndarray
    width: int  # columns of a route array: tasks + start + end
    N: np.ndarray  # (n+1, 5) each node as a segment: E, L, S, 0, Q

    def arrays(self) -> tuple[np.ndarray | float, ...]:
        """The fields of `planner.seq.data.Data`, in order: spread them into a
        `planner.seq.entry` kernel."""
        return (self.T, self.C, self.E, self.L, self.S, self.Q, self.cap, self.starts,
                self.x0, self.ready, self.ends2, self.trivial, self.mw, self.tasks, self.N)


def _finite(a: np.ndarray, big: float) -> np.ndarray:
    return np.clip(np.nan_to_num(a, posinf=big, neginf=-big), -big, big)


def pack(inst: SeqInstance) -> Packed:
    n = inst.n_nodes
    T = np.zeros((n + 1, n + 1))
    # unreachable arcs get a travel time no window can absorb
    T[:n, :n] = _finite(inst.travel, 10 * BIG)
    C = np.zeros((n + 1, n + 1))
    C[:n, :n] = _finite(inst.cost, BIG)
    E = np.full(n + 1, -BIG)
    E[:n] = _finite(inst.earliest, BIG)
    L = np.full(n + 1, BIG)
    L[:n] = _finite(inst.latest, BIG)
    S = np.zeros(n + 1)
    S[:n] = inst.service
    Q = np.zeros(n + 1)
    if inst.demand is not None:
        Q[:n] = inst.demand
    cap = float(inst.capacity) if inst.capacity is not None and inst.demand is not None else BIG
    ends2 = np.where(inst.ends >= 0, inst.ends, n).astype(np.int64)
    trivial = (inst.ends < 0) | (inst.ends == inst.starts)
    x0 = np.maximum(inst.ready, E[inst.starts])
    return Packed(
        T=T,
        C=C,
        E=E,
        L=L,
        S=S,
        Q=Q,
        cap=cap,
        starts=inst.starts.astype(np.int64),
        x0=x0.astype(float),
        ready=inst.ready.astype(float),
        ends2=ends2,
        trivial=trivial,
        mw=float(inst.makespan_weight),
        tasks=inst.tasks.astype(np.int64),
        width=inst.n_tasks + 2,
        N=np.ascontiguousarray(np.column_stack([E, L, S, np.zeros(n + 1), Q])),
    )


def empty_routes(p: Packed, starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    m = starts.shape[0]
    R = np.zeros((m, p.width), dtype=np.int64)
    R[:, 0] = starts
    R[:, 1] = p.ends2
    return R, np.zeros(m, dtype=np.int64)


def to_arrays(
    p: Packed, starts: np.ndarray, routes: list[list[int]]
) -> tuple[np.ndarray, np.ndarray]:
    R, lens = empty_routes(p, starts)
    for v, r in enumerate(routes):
        R[v, 1 : 1 + len(r)] = r
        R[v, 1 + len(r)] = p.ends2[v]
        lens[v] = len(r)
    return R, lens


def from_arrays(R: np.ndarray, lens: np.ndarray) -> list[list[int]]:
    return [[int(x) for x in R[v, 1 : 1 + lens[v]]] for v in range(R.shape[0])]
