"""2-opt: reverse a stretch of one route."""

from __future__ import annotations

from planner.seq.borrow import uncounted
from planner.seq.search.state import improves_one, prefix, refresh, suffix
from planner.seq.segments import cat, finish, node


@uncounted
def two_opt(d, st, v, i, ms):  # type: ignore[no-untyped-def]
    """The first improving reversal of positions i..j (j > i) of route v, applied:
    prefix[i-1] + reversed(i..j) + suffix[j+1]. True if one was."""
    T, C, N, x0, mw = d.T, d.C, d.N, d.x0, d.mw
    R, lens, pre, suf, cost, comp = st.R, st.lens, st.pre, st.suf, st.cost, st.comp
    rev = node(N, R[v, i])
    for j in range(i + 1, lens[v] + 1):
        rev, ok = cat(node(N, R[v, j]), rev, T, C)
        if not ok:
            break
        s, ok = cat(prefix(pre, R, v, i - 1), rev, T, C)
        if not ok:
            continue
        s, ok = cat(s, suffix(suf, R, lens, v, j + 1), T, C)
        f = finish(x0[v], s, ok)
        if f >= 0.0 and improves_one(mw, cost, comp, v, s.c, f, ms):
            a, b = i, j
            while a < b:
                R[v, a], R[v, b] = R[v, b], R[v, a]
                a += 1
                b -= 1
            refresh(d, st, v)
            return True
    return False


__all__ = ["two_opt"]
