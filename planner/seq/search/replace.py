"""Replace: an unserved task takes a served one's place when that is cheaper.

The same number of tasks is served, so lexicographically this is a pure cost
move; the task put out becomes unserved and gets its own chance to be inserted
in the next round.
"""

from __future__ import annotations

from planner.seq.borrow import uncounted
from planner.seq.search.state import improves_one, prefix, refresh, suffix
from planner.seq.segments import EPS, cat, finish, node


@uncounted
def _before(d, st, v, w, u, ms):  # type: ignore[no-untyped-def]
    """u in route v somewhere before w's position w, which it takes out; applied if
    better: prefix[p] + u + mid(p+1..w-1) + suffix[w+1]."""
    T, C, N, x0, mw = d.T, d.C, d.N, d.x0, d.mw
    R, lens, pre, suf, cost, comp = st.R, st.lens, st.pre, st.suf, st.cost, st.comp
    mid = node(N, u)
    for p in range(w - 1, -1, -1):
        ok_mid = True
        if p < w - 1:
            x = node(N, R[v, p + 1])
            if p == w - 2:
                mid = x
            else:
                mid, ok = cat(x, mid, T, C)
                if not ok:
                    break
        s, ok = cat(prefix(pre, R, v, p), node(N, u), T, C)
        if not ok:
            continue
        if p < w - 1:
            s, ok_mid = cat(s, mid, T, C)
        s, ok = cat(s, suffix(suf, R, lens, v, w + 1), T, C)
        f = finish(x0[v], s, ok_mid and ok)
        if f >= 0.0 and improves_one(mw, cost, comp, v, s.c, f, ms):
            for t in range(w - 1, p, -1):
                R[v, t + 1] = R[v, t]
            R[v, p + 1] = u
            return True
    return False


@uncounted
def _after(d, st, v, w, u, ms):  # type: ignore[no-untyped-def]
    """u in route v somewhere after position w, which it takes out; applied if
    better: prefix[w-1] + mid(w+1..p) + u + suffix[p+1]."""
    T, C, N, x0, mw = d.T, d.C, d.N, d.x0, d.mw
    R, lens, pre, suf, cost, comp = st.R, st.lens, st.pre, st.suf, st.cost, st.comp
    mid = node(N, u)
    for p in range(w + 1, lens[v] + 1):
        x = node(N, R[v, p])
        if p == w + 1:
            mid = x
        else:
            mid, ok = cat(mid, x, T, C)
            if not ok:
                break
        s, ok = cat(prefix(pre, R, v, w - 1), mid, T, C)
        if not ok:
            break
        s, ok_u = cat(s, node(N, u), T, C)
        s, ok = cat(s, suffix(suf, R, lens, v, p + 1), T, C)
        f = finish(x0[v], s, ok_u and ok)
        if f >= 0.0 and improves_one(mw, cost, comp, v, s.c, f, ms):
            for t in range(w, p):
                R[v, t] = R[v, t + 1]
            R[v, p] = u
            return True
    return False


@uncounted
def replace(d, st, unserved, k, ms):  # type: ignore[no-untyped-def]
    """The first improving replacement by unserved[k], applied; True if one was."""
    cap, R, lens, pre = d.cap, st.R, st.lens, st.pre
    u = unserved[k]
    for v in range(R.shape[0]):
        n_v = lens[v]
        for w in range(1, n_v + 1):
            out = R[v, w]
            if pre[v, n_v + 1, 4] - d.Q[out] + d.Q[u] > cap + EPS:
                continue
            if _before(d, st, v, w, u, ms) or _after(d, st, v, w, u, ms):
                unserved[k] = out
                refresh(d, st, v)
                return True
    return False


__all__ = ["replace"]
