"""2-opt*: exchange the tails of two routes that end at the same node."""

from __future__ import annotations

import numba as nb

from planner.seq.search.state import fits, improves_two, prefix, refresh, suffix
from planner.seq.segments import cat, finish


@nb.njit(cache=True, inline="always")
def _joined(d, st, a, i, b, j, n):  # type: ignore[no-untyped-def]
    """(feasible, cost, completion) of a[..i] + b[j+1..] as route a, n tasks long."""
    s, ok = cat(prefix(st, a, i), suffix(st, b, j + 1), d.T, d.C)
    f = finish(d.x0[a], s, ok)
    if f < 0.0 or not fits(d, s):
        return False, 0.0, f
    if n == 0 and d.trivial[a]:
        return True, 0.0, d.ready[a]
    return True, s.c, f


@nb.njit(cache=True, inline="always")
def two_opt_star(d, st, a, b, i, ms):  # type: ignore[no-untyped-def]
    """The first improving a[..i] + b[j+1..], b[..j] + a[i+1..], applied; True if one was."""
    R, lens, W = st.R, st.lens, st.R.shape[1]
    for j in range(lens[b] + 1):
        if i == lens[a] and j == lens[b]:
            continue
        na = i + lens[b] - j
        nb_ = j + lens[a] - i
        if na + 2 > W or nb_ + 2 > W:
            continue
        ok, ca, fa = _joined(d, st, a, i, b, j, na)
        if not ok:
            continue
        ok, cb, fb = _joined(d, st, b, j, a, i, nb_)
        if ok and improves_two(d, st, a, b, ca, fa, cb, fb, ms):
            taila = R[a, i + 1 : lens[a] + 2].copy()
            tailb = R[b, j + 1 : lens[b] + 2].copy()
            R[a, i + 1 : i + 1 + tailb.shape[0]] = tailb
            R[b, j + 1 : j + 1 + taila.shape[0]] = taila
            lens[a] = na
            lens[b] = nb_
            refresh(d, st, a)
            refresh(d, st, b)
            return True
    return False


__all__ = ["two_opt_star"]
