"""Or-opt: move a string of 1-3 consecutive tasks (2-3 also reversed) within its route."""

from __future__ import annotations

from planner.seq.borrow import uncounted
from planner.seq.search.state import carried, improves_one, prefix, refresh, suffix
from planner.seq.segments import cat, finish, node


@uncounted
def _later(d, st, v, i, k, s, ms):  # type: ignore[no-untyped-def]
    """The string s (positions i..i+k-1) moved after position j > i+k-1, applied if
    better: prefix[i-1] + mid(i+k..j) + s + suffix[j+1]."""
    T, C, N, x0, mw = d.T, d.C, d.N, d.x0, d.mw
    R, lens, pre, suf, buf, cost, comp = st.R, st.lens, st.pre, st.suf, st.buf, st.cost, st.comp
    mid = s
    for j in range(i + k, lens[v] + 1):
        x = node(N, R[v, j])
        if j == i + k:
            mid = x
        else:
            mid, ok = cat(mid, x, T, C)
            if not ok:
                break
        t, ok = cat(prefix(pre, R, v, i - 1), mid, T, C)
        if not ok:
            break
        t, ok_s = cat(t, s, T, C)
        t, ok = cat(t, suffix(suf, R, lens, v, j + 1), T, C)
        f = finish(x0[v], t, ok_s and ok)
        if f >= 0.0 and improves_one(mw, cost, comp, v, t.c, f, ms):
            for a in range(j - i - k + 1):
                R[v, i + a] = R[v, i + k + a]
            for a in range(k):
                R[v, j - k + 1 + a] = buf[a]
            return True
    return False


@uncounted
def _earlier(d, st, v, i, k, s, ms):  # type: ignore[no-untyped-def]
    """The string s (positions i..i+k-1) moved after position j < i-1, applied if
    better: prefix[j] + s + mid(j+1..i-1) + suffix[i+k]."""
    T, C, N, x0, mw = d.T, d.C, d.N, d.x0, d.mw
    R, lens, pre, suf, buf, cost, comp = st.R, st.lens, st.pre, st.suf, st.buf, st.cost, st.comp
    mid = s
    for j in range(i - 2, -1, -1):
        x = node(N, R[v, j + 1])
        if j == i - 2:
            mid = x
        else:
            mid, ok = cat(x, mid, T, C)
            if not ok:
                break
        t, ok = cat(prefix(pre, R, v, j), s, T, C)
        if not ok:
            continue
        t, ok_m = cat(t, mid, T, C)
        t, ok = cat(t, suffix(suf, R, lens, v, i + k), T, C)
        f = finish(x0[v], t, ok_m and ok)
        if f >= 0.0 and improves_one(mw, cost, comp, v, t.c, f, ms):
            for a in range(i - 1, j, -1):
                R[v, a + k] = R[v, a]
            for a in range(k):
                R[v, j + 1 + a] = buf[a]
            return True
    return False


@uncounted
def or_opt(d, st, v, i, ms):  # type: ignore[no-untyped-def]
    """The first improving or-opt move of the string starting at position i of
    route v, applied (later places tried before earlier); True if one was."""
    T, C, N, R, lens, buf = d.T, d.C, d.N, st.R, st.lens, st.buf
    for k in range(1, 4):
        if i + k - 1 > lens[v]:
            break
        for rev in range(2 if k > 1 else 1):
            s, ok = carried(N, T, C, R, buf, v, i, k, rev == 1)
            if not ok:
                continue
            if _later(d, st, v, i, k, s, ms) or _earlier(d, st, v, i, k, s, ms):
                refresh(d, st, v)
                return True
    return False


__all__ = ["or_opt"]
