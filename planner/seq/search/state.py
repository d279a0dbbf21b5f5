"""What the local search keeps about the current routes, and the O(1) move test.

Prefix and suffix segments of every route are kept (``pre[v, p]`` covers
positions 0..p, ``suf[v, p]`` positions p..end, each row the five fields of a
`Seg`), so a relocate / swap / 2-opt* move is judged in O(1) and an intra-route
move in O(1) amortised by growing its middle segment.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from planner.seq.borrow import borrowed, uncounted
from planner.seq.routes import makespan_without
from planner.seq.segments import EPS, Seg, broken, cat, end, finish, node, start

# a move must gain more than this to be taken (float noise must not cycle)
MIN_GAIN = 1e-7


class State(NamedTuple):
    """The routes under search with their segments (borrowed views, as
    `planner.seq.data.Data`). Typed for mypy; numba types it from its values."""

    R: np.ndarray  # (m, W) routes, see planner.seq.routes
    lens: np.ndarray  # (m,) tasks per route
    pre: np.ndarray  # (m, W, 5) prefix segments
    suf: np.ndarray  # (m, W, 5) suffix segments
    cost: np.ndarray  # (m,) arc cost of each route
    comp: np.ndarray  # (m,) completion time of each route, -1 if infeasible
    buf: np.ndarray  # (4,) nodes of the segment a move carries
    tmp: np.ndarray  # (2 W,) scratch for moves that exchange tails


@nb.njit(cache=True)
def workspace(R):  # type: ignore[no-untyped-def]
    """The arrays a State of routes R needs besides R and lens."""
    m, W = R.shape
    return (np.zeros((m, W, 5)), np.zeros((m, W, 5)), np.zeros(m), np.zeros(m),
            np.empty(4, dtype=np.int64), np.empty(2 * W, dtype=np.int64))


@nb.njit(cache=True)
def new_state(d, R, lens, work):  # type: ignore[no-untyped-def]
    """The search state of routes R (which it goes on modifying in place), made of
    borrowed views (`planner.seq.borrow`): `R`, `lens` and `work` (from `workspace`)
    must outlive it."""
    pre, suf, cost, comp, buf, tmp = work
    st = State(borrowed(R), borrowed(lens), borrowed(pre), borrowed(suf), borrowed(cost),
               borrowed(comp), borrowed(buf), borrowed(tmp))
    for v in range(R.shape[0]):
        refresh(d, st, v)
    return st


@uncounted
def _store(a, v, p, s):  # type: ignore[no-untyped-def]
    a[v, p, 0] = s.e
    a[v, p, 1] = s.l
    a[v, p, 2] = s.d
    a[v, p, 3] = s.c
    a[v, p, 4] = s.q


@uncounted(inline="always")
def prefix(pre, R, v, p):  # type: ignore[no-untyped-def]
    """Route v from its start up to position p (pre is State.pre)."""
    a = pre
    return Seg(a[v, p, 0], a[v, p, 1], a[v, p, 2], a[v, p, 3], a[v, p, 4], R[v, 0], R[v, p])


@uncounted(inline="always")
def suffix(suf, R, lens, v, p):  # type: ignore[no-untyped-def]
    """Route v from position p to its end (suf is State.suf)."""
    a = suf
    return Seg(a[v, p, 0], a[v, p, 1], a[v, p, 2], a[v, p, 3], a[v, p, 4], R[v, p],
               R[v, lens[v] + 1])


@uncounted(forceinline=False)
def refresh(d, st, v):  # type: ignore[no-untyped-def]
    """Recompute route v's segments, cost and completion after it changed.

    A prefix whose join broke a window is stored `broken`; the completion is then
    -1 whatever follows, and cost and load are unaffected, so both come from the
    prefix pass."""
    R, k = st.R, st.lens[v]
    s = start(d, v, R[v, 0])
    _store(st.pre, v, 0, s)
    good = True
    for p in range(1, k + 2):
        u = R[v, p]
        s, ok = cat(s, end(d, u) if p == k + 1 else node(d.N, u), d.T, d.C)
        if not ok:
            s = broken(s)
        good = good and ok
        _store(st.pre, v, p, s)
    if k == 0 and d.trivial[v]:
        st.cost[v], st.comp[v] = 0.0, d.ready[v]
    else:
        st.cost[v], st.comp[v] = s.c, finish(d.x0[v], s, good)
    s = end(d, R[v, k + 1])
    _store(st.suf, v, k + 1, s)
    for p in range(k, -1, -1):
        s, ok = cat(start(d, v, R[v, p]) if p == 0 else node(d.N, R[v, p]), s, d.T, d.C)
        if not ok:
            s = broken(s)
        _store(st.suf, v, p, s)


@uncounted(inline="always")
def improves_one(mw, cost, comp, v, c, f, ms):  # type: ignore[no-untyped-def]
    """Does route v at cost c completing at f lower the objective (arc costs `cost`,
    completions `comp`, makespan now ms, its weight mw)?"""
    delta = c - cost[v]
    if mw > 0.0:
        delta += mw * (max(makespan_without(comp, v, v), f) - ms)
    return delta < -MIN_GAIN


@uncounted(inline="always")
def improves_two(mw, cost, comp, a, b, ca, fa, cb, fb, ms):  # type: ignore[no-untyped-def]
    """Do routes a and b at costs ca, cb completing at fa, fb lower the objective?"""
    delta = ca + cb - cost[a] - cost[b]
    if mw > 0.0:
        delta += mw * (max(makespan_without(comp, a, b), max(fa, fb)) - ms)
    return delta < -MIN_GAIN


@uncounted(inline="always")
def fits(cap, s):  # type: ignore[no-untyped-def]
    """Within the vehicle capacity."""
    return s.q <= cap + EPS


@uncounted(inline="always")
def carried(N, T, C, R, buf, v, i, k, rev):  # type: ignore[no-untyped-def]
    """(segment, ok) of the k nodes of route v from position i, reversed if `rev`;
    the nodes are left in buf for the move to write."""
    for t in range(k):
        buf[t] = R[v, i + k - 1 - t] if rev else R[v, i + t]
    s = node(N, buf[0])
    good = True
    for t in range(1, k):
        s, ok = cat(s, node(N, buf[t]), T, C)
        good = good and ok
    return s, good


__all__ = ["MIN_GAIN", "State", "carried", "fits", "improves_one", "improves_two",
           "new_state", "prefix", "refresh", "suffix", "workspace"]
