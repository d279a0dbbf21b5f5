"""Or-opt: move a string of 1-3 consecutive tasks (2-3 also reversed) within its route."""

from __future__ import annotations

import numba as nb

from planner.seq.search.state import carried, improves_one, prefix, refresh, suffix
from planner.seq.segments import cat, finish, node


@nb.njit(cache=True)
def _later(d, st, v, i, k, s, ms):  # type: ignore[no-untyped-def]
    """The string s (positions i..i+k-1) moved after position j > i+k-1, applied if
    better: prefix[i-1] + mid(i+k..j) + s + suffix[j+1]."""
    R = st.R
    mid = s
    for j in range(i + k, st.lens[v] + 1):
        x = node(d, R[v, j])
        if j == i + k:
            mid = x
        else:
            mid, ok = cat(mid, x, d.T, d.C)
            if not ok:
                break
        t, ok = cat(prefix(st, v, i - 1), mid, d.T, d.C)
        if not ok:
            break
        t, ok_s = cat(t, s, d.T, d.C)
        t, ok = cat(t, suffix(st, v, j + 1), d.T, d.C)
        f = finish(d.x0[v], t, ok_s and ok)
        if f >= 0.0 and improves_one(d, st, v, t.c, f, ms):
            for a in range(j - i - k + 1):
                R[v, i + a] = R[v, i + k + a]
            for a in range(k):
                R[v, j - k + 1 + a] = st.buf[a]
            return True
    return False


@nb.njit(cache=True)
def _earlier(d, st, v, i, k, s, ms):  # type: ignore[no-untyped-def]
    """The string s (positions i..i+k-1) moved after position j < i-1, applied if
    better: prefix[j] + s + mid(j+1..i-1) + suffix[i+k]."""
    R = st.R
    mid = s
    for j in range(i - 2, -1, -1):
        x = node(d, R[v, j + 1])
        if j == i - 2:
            mid = x
        else:
            mid, ok = cat(x, mid, d.T, d.C)
            if not ok:
                break
        t, ok = cat(prefix(st, v, j), s, d.T, d.C)
        if not ok:
            continue
        t, ok_m = cat(t, mid, d.T, d.C)
        t, ok = cat(t, suffix(st, v, i + k), d.T, d.C)
        f = finish(d.x0[v], t, ok_m and ok)
        if f >= 0.0 and improves_one(d, st, v, t.c, f, ms):
            for a in range(i - 1, j, -1):
                R[v, a + k] = R[v, a]
            for a in range(k):
                R[v, j + 1 + a] = st.buf[a]
            return True
    return False


@nb.njit(cache=True)
def or_opt(d, st, v, i, ms):  # type: ignore[no-untyped-def]
    """The first improving or-opt move of the string starting at position i of
    route v, applied (later places tried before earlier); True if one was."""
    for k in range(1, 4):
        if i + k - 1 > st.lens[v]:
            break
        for rev in range(2 if k > 1 else 1):
            s, ok = carried(d, st, v, i, k, rev == 1)
            if not ok:
                continue
            if _later(d, st, v, i, k, s, ms) or _earlier(d, st, v, i, k, s, ms):
                refresh(d, st, v)
                return True
    return False


__all__ = ["or_opt"]
