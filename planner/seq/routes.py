"""Whole routes and solutions evaluated from scratch.

A solution is ``R`` (m, K+2) with ``lens`` (m,): ``R[v, 0]`` is vehicle v's start,
``R[v, 1..lens[v]]`` its tasks, ``R[v, lens[v]+1]`` its end. The objective is the
arc cost plus ``mw`` times the makespan (the latest completion).
"""

from __future__ import annotations

from planner.seq.borrow import uncounted
from planner.seq.segments import EPS, cat, end, finish, node, start


@uncounted
def route_stats(d, R, lens, v):  # type: ignore[no-untyped-def]
    """(cost, completion or -1 if infeasible, load) of route v."""
    k = lens[v]
    if k == 0 and d.trivial[v]:
        return 0.0, d.ready[v], 0.0
    s = start(d, v, R[v, 0])
    good = True
    for p in range(1, k + 2):
        u = R[v, p]
        s, ok = cat(s, end(d, u) if p == k + 1 else node(d.N, u), d.T, d.C)
        good = good and ok
    return s.c, finish(d.x0[v], s, good), s.q


@uncounted
def solution_cost(d, R, lens):  # type: ignore[no-untyped-def]
    """(objective, feasible) of a whole solution."""
    total = 0.0
    ms = 0.0
    good = True
    for v in range(R.shape[0]):
        c, f, q = route_stats(d, R, lens, v)
        total += c
        if f < 0.0 or q > d.cap + EPS:
            good = False
        if f > ms:
            ms = f
    return total + d.mw * ms, good


@uncounted
def makespan(comp):  # type: ignore[no-untyped-def]
    """The latest route completion (0 when none is later)."""
    ms = 0.0
    for w in range(comp.shape[0]):
        if comp[w] > ms:
            ms = comp[w]
    return ms


@uncounted
def makespan_without(comp, a, b):  # type: ignore[no-untyped-def]
    """The latest completion of the routes other than a and b."""
    ms = 0.0
    for r in range(comp.shape[0]):
        if r != a and r != b and comp[r] > ms:
            ms = comp[r]
    return ms


__all__ = ["makespan", "makespan_without", "route_stats", "solution_cost"]
