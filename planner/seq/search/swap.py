"""Swap: exchange strings of 1-2 tasks between two routes (1-1, 2-1, 1-2, 2-2)."""

from __future__ import annotations

from planner.seq.borrow import uncounted
from planner.seq.search.state import fits, improves_two, prefix, refresh, suffix
from planner.seq.segments import cat, finish, node


@uncounted(inline="always")
def _replaced(N, T, C, pre, suf, R, lens, v, i, k, w, j, kw):  # type: ignore[no-untyped-def]
    """(segment, ok) of route v with its positions i..i+k-1 replaced by route w's
    j..j+kw-1."""
    s = prefix(pre, R, v, i - 1)
    for t in range(kw):
        s, ok = cat(s, node(N, R[w, j + t]), T, C)
        if not ok:
            return s, False
    return cat(s, suffix(suf, R, lens, v, i + k), T, C)


@uncounted
def _apply(R, lens, tmp, a, i, ka, b, j, kb):  # type: ignore[no-untyped-def]
    """a's positions i..i+ka-1 exchanged with b's j..j+kb-1 (through tmp: no allocation)."""
    t = 0
    for x in range(j, j + kb):  # a from position i: b's string, then a's rest
        tmp[t] = R[b, x]
        t += 1
    for x in range(i + ka, lens[a] + 2):
        tmp[t] = R[a, x]
        t += 1
    u = t
    for x in range(i, i + ka):  # b from position j: a's string, then b's rest
        tmp[t] = R[a, x]
        t += 1
    for x in range(j + kb, lens[b] + 2):
        tmp[t] = R[b, x]
        t += 1
    for x in range(u):
        R[a, i + x] = tmp[x]
    for x in range(t - u):
        R[b, j + x] = tmp[u + x]
    lens[a] += kb - ka
    lens[b] += ka - kb


@uncounted
def swap(d, st, a, b, i, ms):  # type: ignore[no-untyped-def]
    """The first improving swap of a string at position i of route a with one of
    route b, applied; True if one was."""
    T, C, N, x0, cap, mw = d.T, d.C, d.N, d.x0, d.cap, d.mw
    R, lens, pre, suf, cost, comp = st.R, st.lens, st.pre, st.suf, st.cost, st.comp
    W = R.shape[1]
    for ka in range(1, 3):
        if i + ka - 1 > lens[a]:
            break
        for j in range(1, lens[b] + 1):
            for kb in range(1, 3):
                if j + kb - 1 > lens[b]:
                    break
                if lens[a] - ka + kb + 2 > W or lens[b] - kb + ka + 2 > W:
                    continue
                sa, ok = _replaced(N, T, C, pre, suf, R, lens, a, i, ka, b, j, kb)
                fa = finish(x0[a], sa, ok)
                if fa < 0.0 or not fits(cap, sa):
                    continue
                sb, ok = _replaced(N, T, C, pre, suf, R, lens, b, j, kb, a, i, ka)
                fb = finish(x0[b], sb, ok)
                if fb < 0.0 or not fits(cap, sb):
                    continue
                if improves_two(mw, cost, comp, a, b, sa.c, fa, sb.c, fb, ms):
                    _apply(R, lens, st.tmp, a, i, ka, b, j, kb)
                    refresh(d, st, a)
                    refresh(d, st, b)
                    return True
    return False


__all__ = ["swap"]
