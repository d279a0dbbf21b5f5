"""2-opt*: exchange the tails of two routes that end at the same node."""

from __future__ import annotations

from planner.seq.borrow import uncounted
from planner.seq.search.state import fits, improves_two, prefix, refresh, suffix
from planner.seq.segments import cat, finish


@uncounted
def _exchange(R, lens, tmp, a, i, na, b, j, nb_):  # type: ignore[no-untyped-def]
    """Route a's tail after position i swapped with b's after j, na and nb_ tasks
    left (through tmp: no allocation)."""
    t = 0
    for x in range(j + 1, lens[b] + 2):
        tmp[t] = R[b, x]
        t += 1
    u = t
    for x in range(i + 1, lens[a] + 2):
        tmp[t] = R[a, x]
        t += 1
    for x in range(u):
        R[a, i + 1 + x] = tmp[x]
    for x in range(t - u):
        R[b, j + 1 + x] = tmp[u + x]
    lens[a] = na
    lens[b] = nb_


@uncounted
def two_opt_star(d, st, a, b, i, ms):  # type: ignore[no-untyped-def]
    """The first improving a[..i] + b[j+1..], b[..j] + a[i+1..], applied; True if one was."""
    T, C, x0, ready, trivial, cap, mw = d.T, d.C, d.x0, d.ready, d.trivial, d.cap, d.mw
    R, lens, pre, suf, cost, comp = st.R, st.lens, st.pre, st.suf, st.cost, st.comp
    W = R.shape[1]
    for j in range(lens[b] + 1):
        if i == lens[a] and j == lens[b]:
            continue
        na = i + lens[b] - j
        nb_ = j + lens[a] - i
        if na + 2 > W or nb_ + 2 > W:
            continue
        sa, ok = cat(prefix(pre, R, a, i), suffix(suf, R, lens, b, j + 1), T, C)
        fa = finish(x0[a], sa, ok)
        if fa < 0.0 or not fits(cap, sa):
            continue
        ca = sa.c
        if na == 0 and trivial[a]:
            ca, fa = 0.0, ready[a]
        sb, ok = cat(prefix(pre, R, b, j), suffix(suf, R, lens, a, i + 1), T, C)
        fb = finish(x0[b], sb, ok)
        if fb < 0.0 or not fits(cap, sb):
            continue
        cb = sb.c
        if nb_ == 0 and trivial[b]:
            cb, fb = 0.0, ready[b]
        if improves_two(mw, cost, comp, a, b, ca, fa, cb, fb, ms):
            _exchange(R, lens, st.tmp, a, i, na, b, j, nb_)
            refresh(d, st, a)
            refresh(d, st, b)
            return True
    return False


__all__ = ["two_opt_star"]
