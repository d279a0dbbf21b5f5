"""Insertion of unserved tasks, each at its cheapest feasible place in any route."""

from __future__ import annotations

from planner.seq.borrow import uncounted
from planner.seq.routes import makespan_without
from planner.seq.search.state import fits, prefix, refresh, suffix
from planner.seq.segments import BIG, cat, finish, node


@uncounted
def _cheapest(d, st, u):  # type: ignore[no-untyped-def]
    """(route, position after which) of u's cheapest feasible insertion, or (-1, -1).

    Served first is the objective, so any feasible place beats leaving u out."""
    T, C, N, x0, cap, mw = d.T, d.C, d.N, d.x0, d.cap, d.mw
    R, lens, pre, suf, cost, comp = st.R, st.lens, st.pre, st.suf, st.cost, st.comp
    m, W = R.shape
    best = BIG
    bv = -1
    bp = -1
    for v in range(m):
        if lens[v] + 2 >= W:
            continue
        for p in range(lens[v] + 1):
            s, ok = cat(prefix(pre, R, v, p), node(N, u), T, C)
            if not ok:
                continue
            s, ok = cat(s, suffix(suf, R, lens, v, p + 1), T, C)
            f = finish(x0[v], s, ok)
            if f < 0.0 or not fits(cap, s):
                continue
            delta = s.c - cost[v]
            if mw > 0.0:
                delta += mw * max(makespan_without(comp, v, v), f)
            if delta < best:
                best = delta
                bv = v
                bp = p
    return bv, bp


@uncounted
def insert_unserved(d, st, unserved, n_unserved):  # type: ignore[no-untyped-def]
    """Insert unserved[:n_unserved] one by one where cheapest; in place.

    Returns (unserved left, any inserted); the inserted are swapped past the end."""
    R, lens = st.R, st.lens
    improved = False
    k = 0
    while k < n_unserved:
        u = unserved[k]
        v, p = _cheapest(d, st, u)
        if v < 0:
            k += 1
            continue
        for t in range(lens[v] + 1, p, -1):
            R[v, t + 1] = R[v, t]
        R[v, p + 1] = u
        lens[v] += 1
        refresh(d, st, v)
        n_unserved -= 1
        unserved[k] = unserved[n_unserved]
        improved = True
    return n_unserved, improved


__all__ = ["insert_unserved"]
