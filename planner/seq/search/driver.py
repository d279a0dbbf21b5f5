"""The local search: rounds of every operator until none improves.

Each operator tries one anchor (a task position, a route or a pair of routes),
applies its first improving move and says whether it did; the driver walks the
anchors and stays on one while it keeps improving. Every move keeps all routes
feasible and lowers the objective (arc cost + mw * makespan); inserting an
unserved task always wins (served first is the objective).
"""

from __future__ import annotations

from planner.seq.borrow import uncounted
from planner.seq.routes import makespan
from planner.seq.search.insert import insert_unserved
from planner.seq.search.or_opt import or_opt
from planner.seq.search.relocate import relocate
from planner.seq.search.replace import replace
from planner.seq.search.swap import swap
from planner.seq.search.two_opt import two_opt
from planner.seq.search.two_opt_star import two_opt_star


@uncounted
def _replace_all(d, st, unserved, n_unserved):  # type: ignore[no-untyped-def]
    improved = False
    ms = makespan(st.comp)
    for k in range(n_unserved):
        if replace(d, st, unserved, k, ms):
            ms = makespan(st.comp)
            improved = True
    return improved


@uncounted
def _intra(d, st, v):  # type: ignore[no-untyped-def]
    """Or-opt, then 2-opt, at every position of route v."""
    improved = False
    ms = makespan(st.comp)
    i = 1
    while i <= st.lens[v]:
        if or_opt(d, st, v, i, ms) or two_opt(d, st, v, i, ms):
            ms = makespan(st.comp)
            improved = True
        else:
            i += 1
    return improved


@uncounted
def _inter(d, st, a, b):  # type: ignore[no-untyped-def]
    """Relocate, then swap, at every position of route a towards b; then 2-opt*."""
    improved = False
    ms = makespan(st.comp)
    i = 1
    while i <= st.lens[a]:
        if relocate(d, st, a, b, i, ms) or swap(d, st, a, b, i, ms):
            ms = makespan(st.comp)
            improved = True
        else:
            i += 1
    if a < b and d.ends2[a] == d.ends2[b]:
        i = 0
        while i <= st.lens[a]:
            if two_opt_star(d, st, a, b, i, ms):
                ms = makespan(st.comp)
                improved = True
            i += 1
    return improved


@uncounted(forceinline=False)
def descend(d, st, unserved, n_unserved, max_rounds, stop):  # type: ignore[no-untyped-def]
    """Rounds of insert, replace, intra- and inter-route moves until a round finds
    nothing (or max_rounds); in place, returns the number of unserved tasks left.

    ``stop[0]`` non-zero ends it after the pass under way (`stop.StopFlag`): every move
    leaves the routes feasible, so it stops with a solution, only a less improved one.
    Read once per route pass, it is never seen where it is never set."""
    m = st.R.shape[0]
    for _ in range(max_rounds):
        if stop[0]:
            break
        n_unserved, improved = insert_unserved(d, st, unserved, n_unserved)
        improved |= _replace_all(d, st, unserved, n_unserved)
        for v in range(m):
            if stop[0]:
                return n_unserved
            improved |= _intra(d, st, v)
        if m > 1:
            for a in range(m):
                if stop[0]:
                    return n_unserved
                for b in range(m):
                    if a != b:
                        improved |= _inter(d, st, a, b)
        if not improved:
            break
    return n_unserved


__all__ = ["descend"]
