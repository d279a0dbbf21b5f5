"""Time-window segments and their concatenation (Vidal et al. 2013, hard windows).

A segment summarises a run of consecutive visits: started at its first node at
time a, the run is feasible iff a <= l, and it ends its last service at
max(a, e) + d; c is its arc cost and q its load. Joining two segments is O(1)
(`cat`), so a route assembled from a prefix, a few moved nodes and a suffix is
judged in O(1) per join. As PyVRP's ``DurationSegment``, without time warp: a
join that breaks a window is reported, not priced.

Times use BIG instead of inf so that arithmetic stays finite.
"""

from __future__ import annotations

from typing import NamedTuple

from planner.seq.borrow import uncounted

BIG = 1e15
EPS = 1e-9


class Seg(NamedTuple):
    e: float  # earliest useful start at `first` (later starts wait less)
    l: float  # noqa: E741 - latest feasible start at `first`
    d: float  # duration from the start at `first` to the end of the last service
    c: float  # arc cost inside the segment
    q: float  # load
    first: int
    last: int


@uncounted(inline="always")
def cat(a, b, T, C):  # type: ignore[no-untyped-def]
    """(a then b, ok): ok is False when the join breaks one of b's windows."""
    delta = a.d + T[a.last, b.first]
    wt = b.e - delta - a.l
    if wt < 0.0:
        wt = 0.0
    ok = a.e + delta <= b.l + EPS
    d = a.d + b.d + T[a.last, b.first] + wt
    e = max(b.e - delta, a.e) - wt
    l_ = min(b.l - delta, a.l)
    return Seg(e, l_, d, a.c + b.c + C[a.last, b.first], a.q + b.q, a.first, b.last), ok


@uncounted(inline="always")
def node(N, u):  # type: ignore[no-untyped-def]
    """A single visit of node `u` (its window and service), from the node table N."""
    return Seg(N[u, 0], N[u, 1], N[u, 2], N[u, 3], N[u, 4], u, u)


@uncounted
def start(d, v, s):  # type: ignore[no-untyped-def]
    """Vehicle `v` at its start node `s`: pinned to its departure time x0."""
    return Seg(d.x0[v], d.x0[v], d.S[s], 0.0, d.Q[s], s, s)


@uncounted
def end(d, u):  # type: ignore[no-untyped-def]
    """Arrival at the end node `u`: its deadline only, no service."""
    return Seg(-BIG, d.L[u], 0.0, 0.0, d.Q[u], u, u)


@uncounted
def broken(s):  # type: ignore[no-untyped-def]
    """`s` marked infeasible for any start (kept so later joins stay defined)."""
    return Seg(s.e, -BIG, s.d, s.c, s.q, s.first, s.last)


@uncounted(inline="always")
def finish(x0v, s, ok):  # type: ignore[no-untyped-def]
    """Completion time of a whole route `s` left at x0v, or -1 if infeasible."""
    if not ok or x0v > s.l + EPS:
        return -1.0
    return max(x0v, s.e) + s.d


__all__ = ["BIG", "EPS", "Seg", "broken", "cat", "end", "finish", "node", "start"]
