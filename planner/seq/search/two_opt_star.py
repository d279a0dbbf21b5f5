"""2-opt*: exchange the tails of two routes that end at the same node."""

from __future__ import annotations

import numba as nb

from planner.seq.search.state import fits, improves_two, prefix, refresh, suffix
from planner.seq.segments import cat, finish


@nb.njit(cache=True, inline="always")
def _joined(d, st, a, i, b, j, n):  # type: ignore[no-untyped-def]
    """(feasible, cost, completion) of a[..i] + b[j+1..] as route a, n tasks long."""
    T, C, x0, ready, trivial, cap = d.T, d.C, d.x0, d.ready, d.trivial, d.cap
    R, lens, pre, suf = st.R, st.lens, st.pre, st.suf
    s, ok = cat(prefix(pre, R, a, i), suffix(suf, R, lens, b, j + 1), T, C)
    f = finish(x0[a], s, ok)
    if f < 0.0 or not fits(cap, s):
        return False, 0.0, f
    if n == 0 and trivial[a]:
        return True, 0.0, ready[a]
    return True, s.c, f


@nb.njit(cache=True)
def two_opt_star(d, st, a, b, i, ms):  # type: ignore[no-untyped-def]
    """The first improving a[..i] + b[j+1..], b[..j] + a[i+1..], applied; True if one was."""
    mw, R, cost, comp, lens = d.mw, st.R, st.cost, st.comp, st.lens
    W = R.shape[1]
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
        if ok and improves_two(mw, cost, comp, a, b, ca, fa, cb, fb, ms):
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
