"""The compiled kernels Python calls: flat arguments in, named tuples inside.

A call from Python into numba types every argument; a named tuple costs about
twice a flat argument list there (2.9 vs 1.3 us for the 14 instance arrays,
measured here), which at paper sizes is several per cent of an iteration. So each
entry takes the instance as `Packed.arrays()` spread (``*arrays``) and builds the
`Data` tuple inside compiled code, where it is free.

`planner.jit` warms exactly these.
"""

from __future__ import annotations

import numba as nb

from planner.seq import construction, repair, routes
from planner.seq.borrow import borrowed, keep_alive
from planner.seq.data import Data
from planner.seq.search.driver import descend
from planner.seq.search.insert import insert_unserved as _insert
from planner.seq.search.state import new_state, workspace


@nb.njit(cache=True)
def _data(T, C, E, L, S, Q, cap, starts, x0, ready, ends2, trivial, mw, tasks, N):  # type: ignore[no-untyped-def]
    """The instance as borrowed views (the entry's arguments outlive the call)."""
    return Data(borrowed(T), borrowed(C), borrowed(E), borrowed(L), borrowed(S), borrowed(Q),
                cap, borrowed(starts), borrowed(x0), borrowed(ready), borrowed(ends2),
                borrowed(trivial), mw, borrowed(tasks), borrowed(N))


@nb.njit(cache=True)
def local_search(T, C, E, L, S, Q, cap, starts, x0, ready, ends2, trivial, mw, tasks, N,  # type: ignore[no-untyped-def]
                 R, lens, unserved, n_unserved, max_rounds, stop):
    """Time-window-aware descent on R/lens in place (`search.driver.descend`), cut
    short once stop[0] is set; returns the number of unserved[:n_unserved] left unserved."""
    d = _data(T, C, E, L, S, Q, cap, starts, x0, ready, ends2, trivial, mw, tasks, N)
    work = workspace(R)
    left = descend(d, new_state(d, R, lens, work), borrowed(unserved), n_unserved, max_rounds,
                   borrowed(stop))
    keep_alive(work)
    return left


@nb.njit(cache=True)
def insert_unserved(T, C, E, L, S, Q, cap, starts, x0, ready, ends2, trivial, mw, tasks, N,  # type: ignore[no-untyped-def]
                    R, lens, unserved, n_unserved):
    """Cheapest feasible insertion of the unserved tasks into R, nothing else; in
    place, returns the number left unserved."""
    d = _data(T, C, E, L, S, Q, cap, starts, x0, ready, ends2, trivial, mw, tasks, N)
    work = workspace(R)
    left, _ = _insert(d, new_state(d, R, lens, work), borrowed(unserved), n_unserved)
    keep_alive(work)
    return left


@nb.njit(cache=True)
def construct_colony(T, C, E, L, S, Q, cap, starts, x0, ready, ends2, trivial, mw, tasks, N,  # type: ignore[no-untyped-def]
                     alpha, beta, gamma, xi, tau0, cscale, parallel,
                     tau, pen, cand, q0s, rands, lookahead):
    """`construction.construct_colony`: the best of len(q0s) ants."""
    d = _data(T, C, E, L, S, Q, cap, starts, x0, ready, ends2, trivial, mw, tasks, N)
    rule = construction.Rule(alpha, beta, gamma, xi, tau0, cscale, parallel)
    return construction.construct_colony(d, rule, tau, pen, cand, q0s, rands, lookahead)


@nb.njit(cache=True)
def solution_cost(T, C, E, L, S, Q, cap, starts, x0, ready, ends2, trivial, mw, tasks, N,  # type: ignore[no-untyped-def]
                  R, lens):
    """(objective, feasible) of routes R."""
    d = _data(T, C, E, L, S, Q, cap, starts, x0, ready, ends2, trivial, mw, tasks, N)
    return routes.solution_cost(d, R, lens)


@nb.njit(cache=True)
def route_stats(T, C, E, L, S, Q, cap, starts, x0, ready, ends2, trivial, mw, tasks, N,  # type: ignore[no-untyped-def]
                R, lens, v):
    """(cost, completion or -1 if infeasible, load) of route v of R."""
    d = _data(T, C, E, L, S, Q, cap, starts, x0, ready, ends2, trivial, mw, tasks, N)
    return routes.route_stats(d, R, lens, v)


@nb.njit(cache=True)
def repair_route(T, C, E, L, S, Q, cap, starts, x0, ready, ends2, trivial, mw, tasks, N,  # type: ignore[no-untyped-def]
                 seq, k, v, rand, max_kicks):
    """`repair.repair_route`: seq[:k] reordered for vehicle v; returns its lateness."""
    d = _data(T, C, E, L, S, Q, cap, starts, x0, ready, ends2, trivial, mw, tasks, N)
    return repair.repair_route(d, seq, k, v, rand, max_kicks)


# what planner.jit compiles up front
KERNELS = (local_search, insert_unserved, construct_colony, solution_cost, route_stats,
           repair_route)
__all__ = ["construct_colony", "insert_unserved", "local_search", "repair_route",
           "route_stats", "solution_cost"]
