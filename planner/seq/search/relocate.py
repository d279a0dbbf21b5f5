"""Relocate: move a string of 1-3 tasks (2-3 also reversed) from one route into another."""

from __future__ import annotations

import numba as nb

from planner.seq.search.state import carried, improves_two, prefix, refresh, suffix
from planner.seq.segments import EPS, cat, finish


@nb.njit(cache=True, inline="always")
def _into(d, st, a, b, i, k, s, ca, fa, ms):  # type: ignore[no-untyped-def]
    """The string s (a's positions i..i+k-1) into route b after its position p, the
    first p that improves; applied. Route a without it costs ca, completes at fa."""
    R, lens = st.R, st.lens
    for p in range(lens[b] + 1):
        t, ok = cat(prefix(st, b, p), s, d.T, d.C)
        if not ok:
            continue
        t, ok = cat(t, suffix(st, b, p + 1), d.T, d.C)
        fb = finish(d.x0[b], t, ok)
        if fb >= 0.0 and improves_two(d, st, a, b, ca, fa, t.c, fb, ms):
            for x in range(lens[b] + 1, p, -1):
                R[b, x + k] = R[b, x]
            for x in range(k):
                R[b, p + 1 + x] = st.buf[x]
            lens[b] += k
            for x in range(i, lens[a] + 2 - k):
                R[a, x] = R[a, x + k]
            lens[a] -= k
            return True
    return False


@nb.njit(cache=True, inline="always")
def relocate(d, st, a, b, i, ms):  # type: ignore[no-untyped-def]
    """The first improving relocation of a string starting at position i of route a
    into route b, applied; True if one was."""
    lens = st.lens
    for k in range(1, 4):
        if i + k - 1 > lens[a] or lens[b] + k + 2 > st.R.shape[1]:
            break
        rest, ok = cat(prefix(st, a, i - 1), suffix(st, a, i + k), d.T, d.C)
        fa = finish(d.x0[a], rest, ok)
        ca = rest.c
        if lens[a] == k and d.trivial[a]:
            ca = 0.0
            fa = d.ready[a]
        if fa < 0.0:
            continue
        for rev in range(2 if k > 1 else 1):
            s, ok = carried(d, st, a, i, k, rev == 1)
            if not ok or st.pre[b, lens[b] + 1, 4] + s.q > d.cap + EPS:
                continue
            if _into(d, st, a, b, i, k, s, ca, fa, ms):
                refresh(d, st, a)
                refresh(d, st, b)
                return True
    return False


__all__ = ["relocate"]
