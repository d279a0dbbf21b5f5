"""Repair of a route with unserved tasks merged in: minimise total lateness.

GVNS phase 1 of da Silva & Urrutia (2010): descent on total window violation
with 1-shift moves (one task moved anywhere), kicked by random 1-shifts when
stuck, until a route with no violation is found or the kicks run out.
"""

from __future__ import annotations

import numba as nb

from planner.seq.segments import EPS


@nb.njit(cache=True)
def _lateness(d, seq, k, v):  # type: ignore[no-untyped-def]
    """Total window violation of start -> seq[:k] -> end of vehicle v, the clock
    running on when late."""
    s, end = d.starts[v], d.ends2[v]
    t = d.x0[v] + d.S[s]
    prev = s
    late = 0.0
    for p in range(k + 1):
        u = end if p == k else seq[p]
        a = t + d.T[prev, u]
        if a > d.L[u] + EPS:
            late += a - d.L[u]
        t = a if p == k else max(a, d.E[u]) + d.S[u]
        prev = u
    return late


@nb.njit(cache=True)
def _shifted(seq, buf, k, i, j):  # type: ignore[no-untyped-def]
    """buf = seq[:k] with the task at i moved to j."""
    u = seq[i]
    if j < i:
        buf[:j] = seq[:j]
        buf[j] = u
        buf[j + 1 : i + 1] = seq[j:i]
        buf[i + 1 : k] = seq[i + 1 : k]
    else:
        buf[:i] = seq[:i]
        buf[i:j] = seq[i + 1 : j + 1]
        buf[j] = u
        buf[j + 1 : k] = seq[j + 1 : k]


@nb.njit(cache=True)
def _descend(d, seq, buf, k, v, cur):  # type: ignore[no-untyped-def]
    """First-improvement 1-shift descent on lateness from `cur`; returns the new."""
    improved = True
    while improved and cur > EPS:
        improved = False
        for i in range(k):
            for j in range(k):
                if j == i:
                    continue
                _shifted(seq, buf, k, i, j)
                late = _lateness(d, buf, k, v)
                if late < cur - EPS:
                    seq[:k] = buf[:k]
                    cur = late
                    improved = True
                    break
            if cur <= EPS:
                break
    return cur


@nb.njit(cache=True)
def _kick(seq, k, rand, ri):  # type: ignore[no-untyped-def]
    """Two random 1-shifts in place; returns the next index into rand."""
    for _ in range(2):
        i = int(rand[ri % rand.shape[0]] * k) % k
        j = int(rand[(ri + 1) % rand.shape[0]] * k) % k
        ri += 2
        u = seq[i]
        if j < i:
            for t in range(i, j, -1):
                seq[t] = seq[t - 1]
        else:
            for t in range(i, j):
                seq[t] = seq[t + 1]
        seq[j] = u
    return ri


@nb.njit(cache=True)
def repair_route(d, seq, k, v, rand, max_kicks):  # type: ignore[no-untyped-def]
    """Reorder seq[:k] into a route of vehicle v with no window violation, in place.

    Returns the final lateness (0 = feasible); `rand` drives the kicks."""
    cur = _lateness(d, seq, k, v)
    buf = seq.copy()
    best = cur
    bestseq = seq.copy()
    ri = 0
    for kick in range(max_kicks + 1):
        cur = _descend(d, seq, buf, k, v, cur)
        if cur < best - EPS:
            best = cur
            bestseq[:k] = seq[:k]
        if best <= EPS or kick == max_kicks:
            break
        # kick: from the best, move a few random tasks to random places
        seq[:k] = bestseq[:k]
        ri = _kick(seq, k, rand, ri)
        cur = _lateness(d, seq, k, v)
    seq[:k] = bestseq[:k]
    return best


__all__ = ["repair_route"]
