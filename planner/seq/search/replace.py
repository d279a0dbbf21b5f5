"""Replace: an unserved task takes a served one's place when that is cheaper.

The same number of tasks is served, so lexicographically this is a pure cost
move; the task put out becomes unserved and gets its own chance to be inserted
in the next round.
"""

from __future__ import annotations

import numba as nb

from planner.seq.search.state import improves_one, prefix, refresh, suffix
from planner.seq.segments import EPS, cat, finish, node


@nb.njit(cache=True)
def _before(d, st, v, w, u, ms):  # type: ignore[no-untyped-def]
    """u in route v somewhere before w's position w, which it takes out; applied if
    better: prefix[p] + u + mid(p+1..w-1) + suffix[w+1]."""
    R = st.R
    mid = node(d, u)
    for p in range(w - 1, -1, -1):
        ok_mid = True
        if p < w - 1:
            x = node(d, R[v, p + 1])
            if p == w - 2:
                mid = x
            else:
                mid, ok = cat(x, mid, d.T, d.C)
                if not ok:
                    break
        s, ok = cat(prefix(st, v, p), node(d, u), d.T, d.C)
        if not ok:
            continue
        if p < w - 1:
            s, ok_mid = cat(s, mid, d.T, d.C)
        s, ok = cat(s, suffix(st, v, w + 1), d.T, d.C)
        f = finish(d.x0[v], s, ok_mid and ok)
        if f >= 0.0 and improves_one(d, st, v, s.c, f, ms):
            for t in range(w - 1, p, -1):
                R[v, t + 1] = R[v, t]
            R[v, p + 1] = u
            return True
    return False


@nb.njit(cache=True)
def _after(d, st, v, w, u, ms):  # type: ignore[no-untyped-def]
    """u in route v somewhere after position w, which it takes out; applied if
    better: prefix[w-1] + mid(w+1..p) + u + suffix[p+1]."""
    R = st.R
    mid = node(d, u)
    for p in range(w + 1, st.lens[v] + 1):
        x = node(d, R[v, p])
        if p == w + 1:
            mid = x
        else:
            mid, ok = cat(mid, x, d.T, d.C)
            if not ok:
                break
        s, ok = cat(prefix(st, v, w - 1), mid, d.T, d.C)
        if not ok:
            break
        s, ok_u = cat(s, node(d, u), d.T, d.C)
        s, ok = cat(s, suffix(st, v, p + 1), d.T, d.C)
        f = finish(d.x0[v], s, ok_u and ok)
        if f >= 0.0 and improves_one(d, st, v, s.c, f, ms):
            for t in range(w, p):
                R[v, t] = R[v, t + 1]
            R[v, p] = u
            return True
    return False


@nb.njit(cache=True)
def replace(d, st, unserved, k, ms):  # type: ignore[no-untyped-def]
    """The first improving replacement by unserved[k], applied; True if one was."""
    u = unserved[k]
    for v in range(st.R.shape[0]):
        n_v = st.lens[v]
        for w in range(1, n_v + 1):
            out = st.R[v, w]
            if st.pre[v, n_v + 1, 4] - d.Q[out] + d.Q[u] > d.cap + EPS:
                continue
            if _before(d, st, v, w, u, ms) or _after(d, st, v, w, u, ms):
                unserved[k] = out
                refresh(d, st, v)
                return True
    return False


__all__ = ["replace"]
