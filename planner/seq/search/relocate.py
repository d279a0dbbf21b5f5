"""Relocate: move a string of 1-3 tasks (2-3 also reversed) from one route into another."""

from __future__ import annotations

from planner.seq.borrow import uncounted
from planner.seq.search.state import carried, improves_two, prefix, refresh, suffix
from planner.seq.segments import EPS, cat, finish


@uncounted(inline="always")
def _place(T, C, x0, mw, pre, suf, R, lens, cost, comp, a, b, s, ca, fa, ms):  # type: ignore[no-untyped-def]
    """The first position p of route b after which the string s improves, or -1;
    route a without s costs ca and completes at fa."""
    for p in range(lens[b] + 1):
        t, ok = cat(prefix(pre, R, b, p), s, T, C)
        if not ok:
            continue
        t, ok = cat(t, suffix(suf, R, lens, b, p + 1), T, C)
        fb = finish(x0[b], t, ok)
        if fb >= 0.0 and improves_two(mw, cost, comp, a, b, ca, fa, t.c, fb, ms):
            return p
    return -1


@uncounted
def _move(R, lens, buf, a, i, k, b, p):  # type: ignore[no-untyped-def]
    """The k nodes in buf (a's positions i..) into b after position p."""
    for x in range(lens[b] + 1, p, -1):
        R[b, x + k] = R[b, x]
    for x in range(k):
        R[b, p + 1 + x] = buf[x]
    lens[b] += k
    for x in range(i, lens[a] + 2 - k):
        R[a, x] = R[a, x + k]
    lens[a] -= k


@uncounted
def relocate(d, st, a, b, i, ms):  # type: ignore[no-untyped-def]
    """The first improving relocation of a string starting at position i of route a
    into route b, applied; True if one was."""
    T, C, N, x0, ready, trivial, cap, mw = d.T, d.C, d.N, d.x0, d.ready, d.trivial, d.cap, d.mw
    R, lens, pre, suf, buf, cost, comp = st.R, st.lens, st.pre, st.suf, st.buf, st.cost, st.comp
    for k in range(1, 4):
        if i + k - 1 > lens[a] or lens[b] + k + 2 > R.shape[1]:
            break
        rest, ok = cat(prefix(pre, R, a, i - 1), suffix(suf, R, lens, a, i + k), T, C)
        fa = finish(x0[a], rest, ok)
        ca = rest.c
        if lens[a] == k and trivial[a]:
            ca = 0.0
            fa = ready[a]
        if fa < 0.0:
            continue
        for rev in range(2 if k > 1 else 1):
            s, ok = carried(N, T, C, R, buf, a, i, k, rev == 1)
            if not ok or pre[b, lens[b] + 1, 4] + s.q > cap + EPS:
                continue
            p = _place(T, C, x0, mw, pre, suf, R, lens, cost, comp, a, b, s, ca, fa, ms)
            if p >= 0:
                _move(R, lens, buf, a, i, k, b, p)
                refresh(d, st, a)
                refresh(d, st, b)
                return True
    return False


__all__ = ["relocate"]
