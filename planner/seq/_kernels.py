"""Compiled hot loops of the sequencing core (numba, cached on disk).

Data layout (built by ``planner.seq._data.pack``): nodes 0..n-1 plus a dummy
node n that open routes end at (zero travel and cost into it).  A solution is
``R`` (m, K+2): ``R[v, 0]`` the start, ``R[v, 1..lens[v]]`` the tasks,
``R[v, lens[v]+1]`` the end.  Times use BIG instead of inf so arithmetic stays
finite.

Feasibility and completion of any route built from pieces are O(1) per join
through the time-window segment concatenation of Vidal et al. (2013, hard
windows): a segment is (E, L, D, cost, load) where a visit starting at the first
node at time a is feasible iff a <= L and ends its last service at
max(a, E) + D.  Prefix and suffix segments of every route are kept in ``F*`` /
``B*`` arrays, so a relocate / swap / 2-opt* move is judged in O(1) and an
intra-route move in O(1) amortised by growing its middle segment.
"""

from __future__ import annotations

import numba as nb
import numpy as np

BIG = 1e15
EPS = 1e-9


@nb.njit(cache=True)
def cat(e1, l1, d1, c1, q1, last1, e2, l2, d2, c2, q2, first2, T, C):  # type: ignore[no-untyped-def]
    """Segment concatenation (Vidal 2013, no time warp); ok=False if a window breaks."""
    delta = d1 + T[last1, first2]
    wt = e2 - delta - l1
    if wt < 0.0:
        wt = 0.0
    ok = e1 + delta <= l2 + EPS
    d = d1 + d2 + T[last1, first2] + wt
    e = max(e2 - delta, e1) - wt
    l_ = min(l2 - delta, l1)
    return e, l_, d, c1 + c2 + C[last1, first2], q1 + q2, ok


@nb.njit(cache=True)
def cat_node(e, l_, d, c, q, last, u, E, L, S, Q, T, C):  # type: ignore[no-untyped-def]
    """`cat` of a segment and a single visit of node `u`."""
    return cat(e, l_, d, c, q, last, E[u], L[u], S[u], 0.0, Q[u], u, T, C)


@nb.njit(cache=True)
def cat_prefix(v, p, FE, FL, FD, FC, FQ, R, e2, l2, d2, c2, q2, first2, T, C):  # type: ignore[no-untyped-def]
    """`cat` of route `v`'s prefix up to position `p` (the F* arrays) and a segment."""
    return cat(
        FE[v, p], FL[v, p], FD[v, p], FC[v, p], FQ[v, p], R[v, p], e2, l2, d2, c2, q2, first2, T, C
    )


@nb.njit(cache=True)
def cat_prefix_node(v, p, u, FE, FL, FD, FC, FQ, R, E, L, S, Q, T, C):  # type: ignore[no-untyped-def]
    """`cat` of route `v`'s prefix up to position `p` and a single visit of node `u`."""
    return cat_prefix(v, p, FE, FL, FD, FC, FQ, R, E[u], L[u], S[u], 0.0, Q[u], u, T, C)


@nb.njit(cache=True)
def cat_suffix(e, l_, d, c, q, last, v, p, BE, BL, BD, BC, BQ, R, T, C):  # type: ignore[no-untyped-def]
    """`cat` of a segment and route `v`'s suffix from position `p` (the B* arrays)."""
    return cat(
        e, l_, d, c, q, last, BE[v, p], BL[v, p], BD[v, p], BC[v, p], BQ[v, p], R[v, p], T, C
    )


@nb.njit(cache=True)
def build_route_segments(R, lens, v, T, C, E, L, S, Q, x0, FE, FL, FD, FC, FQ, BE, BL, BD, BC, BQ):  # type: ignore[no-untyped-def]
    """Prefix (F*) and suffix (B*) segment data of route v."""
    k = lens[v]
    s = R[v, 0]
    FE[v, 0] = x0[v]
    FL[v, 0] = x0[v]
    FD[v, 0] = S[s]
    FC[v, 0] = 0.0
    FQ[v, 0] = Q[s]
    for p in range(1, k + 2):
        u = R[v, p]
        if p == k + 1:
            eu, lu, du = -BIG, L[u], 0.0
        else:
            eu, lu, du = E[u], L[u], S[u]
        e, l_, d, c, q, ok = cat(
            FE[v, p - 1],
            FL[v, p - 1],
            FD[v, p - 1],
            FC[v, p - 1],
            FQ[v, p - 1],
            R[v, p - 1],
            eu,
            lu,
            du,
            0.0,
            Q[u],
            u,
            T,
            C,
        )
        if not ok:
            l_ = -BIG
        FE[v, p], FL[v, p], FD[v, p], FC[v, p], FQ[v, p] = e, l_, d, c, q
    end = R[v, k + 1]
    BE[v, k + 1] = -BIG
    BL[v, k + 1] = L[end]
    BD[v, k + 1] = 0.0
    BC[v, k + 1] = 0.0
    BQ[v, k + 1] = Q[end]
    for p in range(k, -1, -1):
        u = R[v, p]
        if p == 0:
            eu, lu, du = x0[v], x0[v], S[u]
        else:
            eu, lu, du = E[u], L[u], S[u]
        e, l_, d, c, q, ok = cat(
            eu,
            lu,
            du,
            0.0,
            Q[u],
            u,
            BE[v, p + 1],
            BL[v, p + 1],
            BD[v, p + 1],
            BC[v, p + 1],
            BQ[v, p + 1],
            R[v, p + 1],
            T,
            C,
        )
        if not ok:
            l_ = -BIG
        BE[v, p], BL[v, p], BD[v, p], BC[v, p], BQ[v, p] = e, l_, d, c, q


@nb.njit(cache=True)
def finish(x0v, e, l_, d, ok):  # type: ignore[no-untyped-def]
    """Completion time of a whole route segment started at x0v, or -1 if infeasible."""
    if not ok or x0v > l_ + EPS:
        return -1.0
    return max(x0v, e) + d


@nb.njit(cache=True)
def route_stats(R, lens, v, T, C, E, L, S, Q, x0, ready, trivial):  # type: ignore[no-untyped-def]
    """(cost, completion or -1 if infeasible, load) of route v from scratch."""
    k = lens[v]
    if k == 0 and trivial[v]:
        return 0.0, ready[v], 0.0
    s = R[v, 0]
    e, l_, d, c, q = x0[v], x0[v], S[s], 0.0, Q[s]
    good = True
    for p in range(1, k + 2):
        u = R[v, p]
        if p == k + 1:
            eu, lu, du = -BIG, L[u], 0.0
        else:
            eu, lu, du = E[u], L[u], S[u]
        e, l_, d, c, q, ok = cat(e, l_, d, c, q, R[v, p - 1], eu, lu, du, 0.0, Q[u], u, T, C)
        good = good and ok
    return c, finish(x0[v], e, l_, d, good), q


@nb.njit(cache=True)
def makespan_without(comp, a, b):  # type: ignore[no-untyped-def]
    ms = 0.0
    for r in range(comp.shape[0]):
        if r != a and r != b and comp[r] > ms:
            ms = comp[r]
    return ms


LOOKAHEAD_MAX_TASKS = 30  # the look-ahead costs O(n) per candidate: small instances only


@nb.njit(cache=True)
def _keep_least_lost(T, L, S, E, tasks, visited, closed, cur, tm, v, i, wbuf, jbuf, cnt):  # type: ignore[no-untyped-def]
    """Look-ahead for tight windows: zero the weight of candidates that strand more tasks.

    A task is stranded by choosing j when it is reachable in its window now, no
    other open vehicle can reach it, and vehicle v can no longer reach it after
    serving j. Served-first is the objective, so the ant only picks among the
    candidates that strand the fewest (time-window look-ahead as in Beam-ACO).
    """
    m = cur.shape[0]
    best = 1 << 30
    lost = np.zeros(cnt, dtype=np.int64)
    for c in range(cnt):
        j = jbuf[c]
        dj = max(tm[v] + T[i, j], E[j]) + S[j]
        n_lost = 0
        for k in tasks:
            if visited[k] or k == j or tm[v] + T[i, k] > L[k] + EPS:
                continue
            if dj + T[j, k] <= L[k] + EPS:
                continue
            other = False
            for w in range(m):
                if w != v and not closed[w] and tm[w] + T[cur[w], k] <= L[k] + EPS:
                    other = True
                    break
            if not other:
                n_lost += 1
        lost[c] = n_lost
        if n_lost < best:
            best = n_lost
    for c in range(cnt):
        if lost[c] > best:
            wbuf[c] = 0.0


@nb.njit(cache=True)
def construct(  # type: ignore[no-untyped-def]
    T,
    C,
    E,
    L,
    S,
    Q,
    cap,
    x0,
    ends2,
    tasks,
    tau,
    pen,
    alpha,
    cand,
    beta,
    gamma,
    q0,
    xi,
    tau0,
    cscale,
    parallel,
    rand,
    R,
    lens,
    lookahead,
):
    """One ant (ACS rule, eq. 7): fills R/lens, returns number of tasks served.

    ``lookahead``: among feasible candidates keep those that strand the fewest other
    tasks (`_keep_least_lost`); the solver turns it on while tasks go unserved.

    Eq. (6): eta = 1/d * 1/(1 + pen) with d = arc cost + waiting (scaled to cost
    units); ``pen`` is alpha * (turn penalty, or the window slack left on arrival,
    normalised) so urgent tasks are preferred. ``cand`` lists each node's nearest
    tasks; the whole task set is scanned only when no candidate is feasible.
    """
    m = x0.shape[0]
    n1 = T.shape[0]
    visited = np.zeros(n1, dtype=np.bool_)
    is_task = np.zeros(n1, dtype=np.bool_)
    for t in tasks:
        is_task[t] = True
    cur = np.empty(m, dtype=np.int64)
    tm = np.empty(m, dtype=np.float64)
    load = np.zeros(m, dtype=np.float64)
    closed = np.zeros(m, dtype=np.bool_)
    for v in range(m):
        cur[v] = R[v, 0]
        tm[v] = x0[v] + S[R[v, 0]]
        lens[v] = 0
    ncand = cand.shape[1]
    wbuf = np.empty(n1, dtype=np.float64)
    jbuf = np.empty(n1, dtype=np.int64)
    ri = 0
    served = 0
    v = 0
    horizon = 0.0
    for t in tasks:
        if L[t] < BIG and L[t] > horizon:
            horizon = L[t]
    if horizon <= 0.0:
        horizon = 1.0
    while True:
        if parallel:
            v = -1
            for w in range(m):
                if not closed[w] and (v < 0 or tm[w] < tm[v]):
                    v = w
            if v < 0:
                break
        elif v >= m:
            break
        i = cur[v]
        end = ends2[v]
        cnt = 0
        for pass_ in range(2):
            if pass_ == 1 and cnt > 0:
                break
            lim = ncand if pass_ == 0 else tasks.shape[0]
            for c in range(lim):
                j = cand[i, c] if pass_ == 0 else tasks[c]
                if j < 0 or visited[j]:
                    continue
                a = tm[v] + T[i, j]
                if a > L[j] + EPS:
                    continue
                if load[v] + Q[j] > cap + EPS:
                    continue
                st = max(a, E[j])
                if st + S[j] + T[j, end] > L[end] + EPS:
                    continue
                d = C[i, j] + cscale * (st - a) + 1e-6
                if pen[0, 0] >= 0.0:
                    p = alpha * pen[i, j]
                else:
                    p = alpha * min(L[j] - a, horizon) / horizon
                eta = 1.0 / d / (1.0 + p)
                wbuf[cnt] = (tau[i, j] ** beta) * (eta**gamma)
                jbuf[cnt] = j
                cnt += 1
        if cnt == 0:
            closed[v] = True
            if not parallel:
                v += 1
            continue
        if lookahead and cnt > 1:
            _keep_least_lost(T, L, S, E, tasks, visited, closed, cur, tm, v, i, wbuf, jbuf, cnt)
        r1 = rand[ri]
        r2 = rand[ri + 1]
        ri += 2
        if ri + 2 > rand.shape[0]:
            ri = 0
        pick = 0
        if r1 < q0:
            for c in range(1, cnt):
                if wbuf[c] > wbuf[pick]:
                    pick = c
        else:
            tot = 0.0
            for c in range(cnt):
                tot += wbuf[c]
            x = r2 * tot
            acc = 0.0
            pick = cnt - 1
            for c in range(cnt):
                acc += wbuf[c]
                if acc >= x:
                    pick = c
                    break
        j = jbuf[pick]
        # ACS local update keeps later ants from copying this one
        tau[i, j] = (1.0 - xi) * tau[i, j] + xi * tau0
        a = tm[v] + T[i, j]
        tm[v] = max(a, E[j]) + S[j]
        load[v] += Q[j]
        visited[j] = True
        lens[v] += 1
        R[v, lens[v]] = j
        cur[v] = j
        served += 1
    for w in range(m):
        R[w, lens[w] + 1] = ends2[w]
    return served


@nb.njit(cache=True)
def _refresh(
    R,
    lens,
    v,
    T,
    C,
    E,
    L,
    S,
    Q,
    x0,
    ready,
    trivial,
    FE,
    FL,
    FD,
    FC,
    FQ,
    BE,
    BL,
    BD,
    BC,
    BQ,
    cost,
    comp,
):  # type: ignore[no-untyped-def]
    build_route_segments(R, lens, v, T, C, E, L, S, Q, x0, FE, FL, FD, FC, FQ, BE, BL, BD, BC, BQ)
    c, f, q = route_stats(R, lens, v, T, C, E, L, S, Q, x0, ready, trivial)
    cost[v] = c
    comp[v] = f


@nb.njit(cache=True)
def _makespan(comp):  # type: ignore[no-untyped-def]
    """The latest route completion (0 when none is later)."""
    ms = 0.0
    for w in range(comp.shape[0]):
        if comp[w] > ms:
            ms = comp[w]
    return ms


@nb.njit(cache=True)
def _insert_unserved(  # type: ignore[no-untyped-def]
    T, C, E, L, S, Q, cap, x0, ready, trivial, mw, R, lens, unserved, n_unserved,
    FE, FL, FD, FC, FQ, BE, BL, BD, BC, BQ, cost, comp,
):
    """Insert each unserved task at its cheapest feasible position in any route, in
    turn (segments refreshed after each); returns (unserved left, any inserted)."""
    m, W = R.shape
    improved = False
    k = 0
    while k < n_unserved:
        u = unserved[k]
        best = BIG
        bv = -1
        bp = -1
        for v in range(m):
            if lens[v] + 2 >= W:
                continue
            for p in range(lens[v] + 1):
                e, l_, d, c, q, ok = cat_prefix_node(
                    v, p, u, FE, FL, FD, FC, FQ, R, E, L, S, Q, T, C
                )
                if not ok:
                    continue
                e, l_, d, c, q, ok = cat_suffix(
                    e, l_, d, c, q, u, v, p + 1, BE, BL, BD, BC, BQ, R, T, C
                )
                f = finish(x0[v], e, l_, d, ok)
                if f < 0.0 or q > cap + EPS:
                    continue
                delta = c - cost[v]
                if mw > 0.0:
                    delta += mw * max(makespan_without(comp, v, v), f)
                if delta < best:
                    best = delta
                    bv = v
                    bp = p
        if bv >= 0:
            for p in range(lens[bv] + 1, bp, -1):
                R[bv, p + 1] = R[bv, p]
            R[bv, bp + 1] = u
            lens[bv] += 1
            _refresh(
                R,
                lens,
                bv,
                T,
                C,
                E,
                L,
                S,
                Q,
                x0,
                ready,
                trivial,
                FE,
                FL,
                FD,
                FC,
                FQ,
                BE,
                BL,
                BD,
                BC,
                BQ,
                cost,
                comp,
            )
            n_unserved -= 1
            unserved[k] = unserved[n_unserved]
            improved = True
        else:
            k += 1
    return n_unserved, improved


@nb.njit(cache=True)
def insert_unserved(  # type: ignore[no-untyped-def]
    T, C, E, L, S, Q, cap, x0, ready, trivial, mw, R, lens, unserved, n_unserved,
):
    """Cheapest feasible insertion of the unserved tasks into routes R, nothing else
    (the insertion step of `local_search`); in place, returns the unserved left."""
    m, W = R.shape
    FE = np.zeros((m, W))
    FL = np.zeros((m, W))
    FD = np.zeros((m, W))
    FC = np.zeros((m, W))
    FQ = np.zeros((m, W))
    BE = np.zeros((m, W))
    BL = np.zeros((m, W))
    BD = np.zeros((m, W))
    BC = np.zeros((m, W))
    BQ = np.zeros((m, W))
    cost = np.zeros(m)
    comp = np.zeros(m)
    for v in range(m):
        _refresh(R, lens, v, T, C, E, L, S, Q, x0, ready, trivial, FE, FL, FD, FC, FQ,
                 BE, BL, BD, BC, BQ, cost, comp)
    left, _ = _insert_unserved(
        T, C, E, L, S, Q, cap, x0, ready, trivial, mw, R, lens, unserved, n_unserved,
        FE, FL, FD, FC, FQ, BE, BL, BD, BC, BQ, cost, comp,
    )
    return left


@nb.njit(cache=True)
def local_search(  # type: ignore[no-untyped-def]
    T,
    C,
    E,
    L,
    S,
    Q,
    cap,
    x0,
    ready,
    ends2,
    trivial,
    mw,
    R,
    lens,
    unserved,
    n_unserved,
    max_rounds,
):
    """Time-window-aware descent: insert unserved, or-opt, 2-opt, relocate, swap, 2-opt*.

    Modifies R/lens/unserved in place; returns the new number of unserved tasks.
    Every move is accepted only if all routes stay feasible and the objective
    (arc cost + mw * makespan) drops; inserting an unserved task always wins
    (lexicographic objective).
    """
    m, W = R.shape
    FE = np.zeros((m, W))
    FL = np.zeros((m, W))
    FD = np.zeros((m, W))  # noqa: E702
    FC = np.zeros((m, W))
    FQ = np.zeros((m, W))  # noqa: E702
    BE = np.zeros((m, W))
    BL = np.zeros((m, W))
    BD = np.zeros((m, W))  # noqa: E702
    BC = np.zeros((m, W))
    BQ = np.zeros((m, W))  # noqa: E702
    cost = np.zeros(m)
    comp = np.zeros(m)
    for v in range(m):
        _refresh(
            R,
            lens,
            v,
            T,
            C,
            E,
            L,
            S,
            Q,
            x0,
            ready,
            trivial,
            FE,
            FL,
            FD,
            FC,
            FQ,
            BE,
            BL,
            BD,
            BC,
            BQ,
            cost,
            comp,
        )
    seg = np.empty(4, dtype=np.int64)
    for _round in range(max_rounds):
        # --- insertion of unserved tasks (cheapest feasible position anywhere)
        n_unserved, improved = _insert_unserved(
            T, C, E, L, S, Q, cap, x0, ready, trivial, mw, R, lens, unserved, n_unserved,
            FE, FL, FD, FC, FQ, BE, BL, BD, BC, BQ, cost, comp,
        )
        ms_all = _makespan(comp)
        # --- replace: an unserved task takes a served one's place when that is cheaper
        # (same number served, so lexicographically a pure cost move; w becomes unserved
        # and gets its own chance to be inserted next round)
        for k in range(n_unserved):
            u = unserved[k]
            bv = -1
            for v in range(m):
                if bv >= 0:
                    break
                n_v = lens[v]
                for qq in range(1, n_v + 1):
                    if bv >= 0:
                        break
                    w = R[v, qq]
                    if FQ[v, n_v + 1] - Q[w] + Q[u] > cap + EPS:
                        continue
                    # u goes before w's old place: pre[p] + u + mid(p+1..qq-1) + suf[qq+1]
                    mfirst = -1
                    mlast = -1
                    me, ml, md, mc, mq = 0.0, 0.0, 0.0, 0.0, 0.0
                    for p in range(qq - 1, -1, -1):
                        if p < qq - 1:
                            x = R[v, p + 1]
                            if mfirst < 0:
                                me, ml, md, mc, mq = E[x], L[x], S[x], 0.0, Q[x]
                                mfirst = x
                                mlast = x
                                ok = True
                            else:
                                me, ml, md, mc, mq, ok = cat(
                                    E[x], L[x], S[x], 0.0, Q[x], x, me, ml, md, mc, mq, mfirst, T, C
                                )
                                mfirst = x
                            if not ok:
                                break
                        e, l_, d, c, q, ok1 = cat_prefix_node(
                            v, p, u, FE, FL, FD, FC, FQ, R, E, L, S, Q, T, C
                        )
                        if not ok1:
                            continue
                        lastn = u
                        ok2 = True
                        if mfirst >= 0:
                            e, l_, d, c, q, ok2 = cat(
                                e, l_, d, c, q, u, me, ml, md, mc, mq, mfirst, T, C
                            )
                            lastn = mlast
                        e, l_, d, c, q, ok3 = cat_suffix(
                            e, l_, d, c, q, lastn, v, qq + 1, BE, BL, BD, BC, BQ, R, T, C
                        )
                        f = finish(x0[v], e, l_, d, ok2 and ok3)
                        if f < 0.0:
                            continue
                        delta = c - cost[v]
                        if mw > 0.0:
                            delta += mw * (max(makespan_without(comp, v, v), f) - ms_all)
                        if delta < -1e-7:
                            for t in range(qq - 1, p, -1):
                                R[v, t + 1] = R[v, t]
                            R[v, p + 1] = u
                            unserved[k] = w
                            bv = v
                            break
                    if bv >= 0:
                        break
                    # u goes after: pre[qq-1] + mid(qq+1..p) + u + suf[p+1]
                    mfirst = -1
                    for p in range(qq + 1, n_v + 1):
                        x = R[v, p]
                        if mfirst < 0:
                            me, ml, md, mc, mq = E[x], L[x], S[x], 0.0, Q[x]
                            mfirst = x
                            mlast = x
                            ok = True
                        else:
                            me, ml, md, mc, mq, ok = cat_node(
                                me, ml, md, mc, mq, mlast, x, E, L, S, Q, T, C
                            )
                            mlast = x
                        if not ok:
                            break
                        e, l_, d, c, q, ok1 = cat_prefix(
                            v, qq - 1, FE, FL, FD, FC, FQ, R, me, ml, md, mc, mq, mfirst, T, C
                        )
                        if not ok1:
                            break
                        e, l_, d, c, q, ok2 = cat_node(e, l_, d, c, q, mlast, u, E, L, S, Q, T, C)
                        e, l_, d, c, q, ok3 = cat_suffix(
                            e, l_, d, c, q, u, v, p + 1, BE, BL, BD, BC, BQ, R, T, C
                        )
                        f = finish(x0[v], e, l_, d, ok2 and ok3)
                        if f < 0.0:
                            continue
                        delta = c - cost[v]
                        if mw > 0.0:
                            delta += mw * (max(makespan_without(comp, v, v), f) - ms_all)
                        if delta < -1e-7:
                            for t in range(qq, p):
                                R[v, t] = R[v, t + 1]
                            R[v, p] = u
                            unserved[k] = w
                            bv = v
                            break
            if bv >= 0:
                _refresh(
                    R,
                    lens,
                    bv,
                    T,
                    C,
                    E,
                    L,
                    S,
                    Q,
                    x0,
                    ready,
                    trivial,
                    FE,
                    FL,
                    FD,
                    FC,
                    FQ,
                    BE,
                    BL,
                    BD,
                    BC,
                    BQ,
                    cost,
                    comp,
                )
                ms_all = _makespan(comp)
                improved = True
        # --- intra-route: or-opt (segments of 1..3, also reversed) and 2-opt
        for v in range(m):
            i = 1
            while i <= lens[v]:
                moved = False
                for kk in range(1, 4):
                    if i + kk - 1 > lens[v] or moved:
                        break
                    for rev in range(2):
                        if moved or (rev == 1 and kk == 1):
                            break
                        # the segment's own data
                        for t in range(kk):
                            seg[t] = R[v, i + kk - 1 - t] if rev else R[v, i + t]
                        se, sl, sd, sc, sq = E[seg[0]], L[seg[0]], S[seg[0]], 0.0, Q[seg[0]]
                        sok = True
                        for t in range(1, kk):
                            se, sl, sd, sc, sq, ok = cat(
                                se,
                                sl,
                                sd,
                                sc,
                                sq,
                                seg[t - 1],
                                E[seg[t]],
                                L[seg[t]],
                                S[seg[t]],
                                0.0,
                                Q[seg[t]],
                                seg[t],
                                T,
                                C,
                            )
                            sok = sok and ok
                        if not sok:
                            continue
                        first, last = seg[0], seg[kk - 1]
                        # forward: prefix[i-1] + mid(i+kk..j) + seg + suffix[j+1]
                        me, ml, md, mc, mq = 0.0, 0.0, 0.0, 0.0, 0.0
                        mfirst = -1
                        mlast = -1
                        for j in range(i + kk, lens[v] + 1):
                            u = R[v, j]
                            if mfirst < 0:
                                me, ml, md, mc, mq, mfirst, mlast = (
                                    E[u],
                                    L[u],
                                    S[u],
                                    0.0,
                                    Q[u],
                                    u,
                                    u,
                                )
                                ok = True
                            else:
                                me, ml, md, mc, mq, ok = cat_node(
                                    me, ml, md, mc, mq, mlast, u, E, L, S, Q, T, C
                                )
                                mlast = u
                            if not ok:
                                break
                            e, l_, d, c, q, ok1 = cat_prefix(
                                v, i - 1, FE, FL, FD, FC, FQ, R, me, ml, md, mc, mq, mfirst, T, C
                            )
                            if not ok1:
                                break
                            e, l_, d, c, q, ok2 = cat(
                                e, l_, d, c, q, mlast, se, sl, sd, sc, sq, first, T, C
                            )
                            e, l_, d, c, q, ok3 = cat_suffix(
                                e, l_, d, c, q, last, v, j + 1, BE, BL, BD, BC, BQ, R, T, C
                            )
                            f = finish(x0[v], e, l_, d, ok2 and ok3)
                            if f < 0.0:
                                continue
                            delta = c - cost[v]
                            if mw > 0.0:
                                delta += mw * (max(makespan_without(comp, v, v), f) - ms_all)
                            if delta < -1e-7:
                                # apply: rows i..j become mid then seg
                                for t in range(j - i - kk + 1):
                                    R[v, i + t] = R[v, i + kk + t]
                                for t in range(kk):
                                    R[v, j - kk + 1 + t] = seg[t]
                                moved = True
                                break
                        if moved:
                            break
                        # backward: prefix[j] + seg + mid(j+1..i-1) + suffix[i+kk]
                        mfirst = -1
                        for j in range(i - 2, -1, -1):
                            u = R[v, j + 1]
                            if mfirst < 0:
                                me, ml, md, mc, mq, mfirst, mlast = (
                                    E[u],
                                    L[u],
                                    S[u],
                                    0.0,
                                    Q[u],
                                    u,
                                    u,
                                )
                                ok = True
                            else:
                                me, ml, md, mc, mq, ok = cat(
                                    E[u], L[u], S[u], 0.0, Q[u], u, me, ml, md, mc, mq, mfirst, T, C
                                )
                                mfirst = u
                            if not ok:
                                break
                            e, l_, d, c, q, ok1 = cat_prefix(
                                v, j, FE, FL, FD, FC, FQ, R, se, sl, sd, sc, sq, first, T, C
                            )
                            if not ok1:
                                continue
                            e, l_, d, c, q, ok2 = cat(
                                e, l_, d, c, q, last, me, ml, md, mc, mq, mfirst, T, C
                            )
                            e, l_, d, c, q, ok3 = cat_suffix(
                                e, l_, d, c, q, mlast, v, i + kk, BE, BL, BD, BC, BQ, R, T, C
                            )
                            f = finish(x0[v], e, l_, d, ok2 and ok3)
                            if f < 0.0:
                                continue
                            delta = c - cost[v]
                            if mw > 0.0:
                                delta += mw * (max(makespan_without(comp, v, v), f) - ms_all)
                            if delta < -1e-7:
                                for t in range(i - 1, j, -1):
                                    R[v, t + kk] = R[v, t]
                                for t in range(kk):
                                    R[v, j + 1 + t] = seg[t]
                                moved = True
                                break
                if not moved:
                    # 2-opt: prefix[i-1] + reversed(i..j) + suffix[j+1]
                    re_, rl, rd, rc, rq = E[R[v, i]], L[R[v, i]], S[R[v, i]], 0.0, Q[R[v, i]]
                    rfirst = R[v, i]
                    rlast = R[v, i]
                    for j in range(i + 1, lens[v] + 1):
                        u = R[v, j]
                        re_, rl, rd, rc, rq, ok = cat(
                            E[u], L[u], S[u], 0.0, Q[u], u, re_, rl, rd, rc, rq, rfirst, T, C
                        )
                        rfirst = u
                        if not ok:
                            break
                        e, l_, d, c, q, ok1 = cat_prefix(
                            v, i - 1, FE, FL, FD, FC, FQ, R, re_, rl, rd, rc, rq, rfirst, T, C
                        )
                        if not ok1:
                            continue
                        e, l_, d, c, q, ok2 = cat_suffix(
                            e, l_, d, c, q, rlast, v, j + 1, BE, BL, BD, BC, BQ, R, T, C
                        )
                        f = finish(x0[v], e, l_, d, ok2)
                        if f < 0.0:
                            continue
                        delta = c - cost[v]
                        if mw > 0.0:
                            delta += mw * (max(makespan_without(comp, v, v), f) - ms_all)
                        if delta < -1e-7:
                            a_, b_ = i, j
                            while a_ < b_:
                                tmp = R[v, a_]
                                R[v, a_] = R[v, b_]
                                R[v, b_] = tmp
                                a_ += 1
                                b_ -= 1
                            moved = True
                            break
                if moved:
                    _refresh(
                        R,
                        lens,
                        v,
                        T,
                        C,
                        E,
                        L,
                        S,
                        Q,
                        x0,
                        ready,
                        trivial,
                        FE,
                        FL,
                        FD,
                        FC,
                        FQ,
                        BE,
                        BL,
                        BD,
                        BC,
                        BQ,
                        cost,
                        comp,
                    )
                    ms_all = _makespan(comp)
                    improved = True
                else:
                    i += 1
        # --- inter-route: relocate (1..3), swap (1-1, 2-1, 1-2, 2-2), 2-opt*
        if m > 1:
            for a in range(m):
                for b in range(m):
                    if a == b:
                        continue
                    i = 1
                    while i <= lens[a]:
                        moved = False
                        # relocate seg of a (len kk, maybe reversed) into b after position p
                        for kk in range(1, 4):
                            if i + kk - 1 > lens[a] or moved:
                                break
                            if lens[b] + kk + 2 > W:
                                break
                            ea, la, da, ca, qa, oka = cat_suffix(
                                FE[a, i - 1],
                                FL[a, i - 1],
                                FD[a, i - 1],
                                FC[a, i - 1],
                                FQ[a, i - 1],
                                R[a, i - 1],
                                a,
                                i + kk,
                                BE,
                                BL,
                                BD,
                                BC,
                                BQ,
                                R,
                                T,
                                C,
                            )
                            fa = finish(x0[a], ea, la, da, oka)
                            if lens[a] == kk and trivial[a]:
                                ca = 0.0
                                fa = ready[a]
                            if fa < 0.0:
                                continue
                            for rev in range(2):
                                if moved or (rev == 1 and kk == 1):
                                    break
                                for t in range(kk):
                                    seg[t] = R[a, i + kk - 1 - t] if rev else R[a, i + t]
                                se, sl, sd, sc, sq = E[seg[0]], L[seg[0]], S[seg[0]], 0.0, Q[seg[0]]
                                sok = True
                                for t in range(1, kk):
                                    se, sl, sd, sc, sq, ok = cat(
                                        se,
                                        sl,
                                        sd,
                                        sc,
                                        sq,
                                        seg[t - 1],
                                        E[seg[t]],
                                        L[seg[t]],
                                        S[seg[t]],
                                        0.0,
                                        Q[seg[t]],
                                        seg[t],
                                        T,
                                        C,
                                    )
                                    sok = sok and ok
                                if not sok or FQ[b, lens[b] + 1] + sq > cap + EPS:
                                    continue
                                first, last = seg[0], seg[kk - 1]
                                for p in range(lens[b] + 1):
                                    e, l_, d, c, q, ok1 = cat_prefix(
                                        b, p, FE, FL, FD, FC, FQ, R, se, sl, sd, sc, sq, first, T, C
                                    )
                                    if not ok1:
                                        continue
                                    e, l_, d, c, q, ok2 = cat_suffix(
                                        e, l_, d, c, q, last, b, p + 1, BE, BL, BD, BC, BQ, R, T, C
                                    )
                                    fb = finish(x0[b], e, l_, d, ok2)
                                    if fb < 0.0:
                                        continue
                                    delta = ca + c - cost[a] - cost[b]
                                    if mw > 0.0:
                                        delta += mw * (
                                            max(makespan_without(comp, a, b), max(fa, fb)) - ms_all
                                        )
                                    if delta < -1e-7:
                                        for t in range(lens[b] + 1, p, -1):
                                            R[b, t + kk] = R[b, t]
                                        for t in range(kk):
                                            R[b, p + 1 + t] = seg[t]
                                        lens[b] += kk
                                        for t in range(i, lens[a] + 2 - kk):
                                            R[a, t] = R[a, t + kk]
                                        lens[a] -= kk
                                        moved = True
                                        break
                        # swap seg a[i..i+ka-1] with b[j..j+kb-1]
                        if not moved:
                            for ka in range(1, 3):
                                if moved or i + ka - 1 > lens[a]:
                                    break
                                for j in range(1, lens[b] + 1):
                                    if moved:
                                        break
                                    for kb in range(1, 3):
                                        if j + kb - 1 > lens[b]:
                                            break
                                        if lens[a] - ka + kb + 2 > W or lens[b] - kb + ka + 2 > W:
                                            continue
                                        # new a = pre_a[i-1] + b-seg + suf_a[i+ka]
                                        e, l_, d, c, q = (
                                            FE[a, i - 1],
                                            FL[a, i - 1],
                                            FD[a, i - 1],
                                            FC[a, i - 1],
                                            FQ[a, i - 1],
                                        )
                                        prev = R[a, i - 1]
                                        good = True
                                        for t in range(kb):
                                            u = R[b, j + t]
                                            e, l_, d, c, q, ok = cat_node(
                                                e, l_, d, c, q, prev, u, E, L, S, Q, T, C
                                            )
                                            good = good and ok
                                            prev = u
                                        if not good:
                                            continue
                                        e, l_, d, c, q, ok = cat_suffix(
                                            e,
                                            l_,
                                            d,
                                            c,
                                            q,
                                            prev,
                                            a,
                                            i + ka,
                                            BE,
                                            BL,
                                            BD,
                                            BC,
                                            BQ,
                                            R,
                                            T,
                                            C,
                                        )
                                        fa = finish(x0[a], e, l_, d, ok)
                                        if fa < 0.0 or q > cap + EPS:
                                            continue
                                        ca = c
                                        e, l_, d, c, q = (
                                            FE[b, j - 1],
                                            FL[b, j - 1],
                                            FD[b, j - 1],
                                            FC[b, j - 1],
                                            FQ[b, j - 1],
                                        )
                                        prev = R[b, j - 1]
                                        for t in range(ka):
                                            u = R[a, i + t]
                                            e, l_, d, c, q, ok = cat_node(
                                                e, l_, d, c, q, prev, u, E, L, S, Q, T, C
                                            )
                                            good = good and ok
                                            prev = u
                                        if not good:
                                            continue
                                        e, l_, d, c, q, ok = cat_suffix(
                                            e,
                                            l_,
                                            d,
                                            c,
                                            q,
                                            prev,
                                            b,
                                            j + kb,
                                            BE,
                                            BL,
                                            BD,
                                            BC,
                                            BQ,
                                            R,
                                            T,
                                            C,
                                        )
                                        fb = finish(x0[b], e, l_, d, ok)
                                        if fb < 0.0 or q > cap + EPS:
                                            continue
                                        delta = ca + c - cost[a] - cost[b]
                                        if mw > 0.0:
                                            delta += mw * (
                                                max(makespan_without(comp, a, b), max(fa, fb))
                                                - ms_all
                                            )
                                        if delta < -1e-7:
                                            tmpa = R[a, i : i + ka].copy()
                                            tmpb = R[b, j : j + kb].copy()
                                            resta = R[a, i + ka : lens[a] + 2].copy()
                                            restb = R[b, j + kb : lens[b] + 2].copy()
                                            R[a, i : i + kb] = tmpb
                                            R[a, i + kb : i + kb + resta.shape[0]] = resta
                                            R[b, j : j + ka] = tmpa
                                            R[b, j + ka : j + ka + restb.shape[0]] = restb
                                            lens[a] += kb - ka
                                            lens[b] += ka - kb
                                            moved = True
                                            break
                        if moved:
                            _refresh(
                                R,
                                lens,
                                a,
                                T,
                                C,
                                E,
                                L,
                                S,
                                Q,
                                x0,
                                ready,
                                trivial,
                                FE,
                                FL,
                                FD,
                                FC,
                                FQ,
                                BE,
                                BL,
                                BD,
                                BC,
                                BQ,
                                cost,
                                comp,
                            )
                            _refresh(
                                R,
                                lens,
                                b,
                                T,
                                C,
                                E,
                                L,
                                S,
                                Q,
                                x0,
                                ready,
                                trivial,
                                FE,
                                FL,
                                FD,
                                FC,
                                FQ,
                                BE,
                                BL,
                                BD,
                                BC,
                                BQ,
                                cost,
                                comp,
                            )
                            ms_all = _makespan(comp)
                            improved = True
                        else:
                            i += 1
                    # 2-opt*: a[..i] + b[j+1..], b[..j] + a[i+1..] (same end node only)
                    if a < b and ends2[a] == ends2[b]:
                        i = 0
                        while i <= lens[a]:
                            moved = False
                            for j in range(lens[b] + 1):
                                if i == lens[a] and j == lens[b]:
                                    continue
                                na = i + lens[b] - j
                                nb_ = j + lens[a] - i
                                if na + 2 > W or nb_ + 2 > W:
                                    continue
                                e, l_, d, c, q, ok = cat_suffix(
                                    FE[a, i],
                                    FL[a, i],
                                    FD[a, i],
                                    FC[a, i],
                                    FQ[a, i],
                                    R[a, i],
                                    b,
                                    j + 1,
                                    BE,
                                    BL,
                                    BD,
                                    BC,
                                    BQ,
                                    R,
                                    T,
                                    C,
                                )
                                fa = finish(x0[a], e, l_, d, ok)
                                if fa < 0.0 or q > cap + EPS:
                                    continue
                                ca = c
                                if na == 0 and trivial[a]:
                                    ca = 0.0
                                    fa = ready[a]
                                e, l_, d, c, q, ok = cat_suffix(
                                    FE[b, j],
                                    FL[b, j],
                                    FD[b, j],
                                    FC[b, j],
                                    FQ[b, j],
                                    R[b, j],
                                    a,
                                    i + 1,
                                    BE,
                                    BL,
                                    BD,
                                    BC,
                                    BQ,
                                    R,
                                    T,
                                    C,
                                )
                                fb = finish(x0[b], e, l_, d, ok)
                                if fb < 0.0 or q > cap + EPS:
                                    continue
                                if nb_ == 0 and trivial[b]:
                                    c = 0.0
                                    fb = ready[b]
                                delta = ca + c - cost[a] - cost[b]
                                if mw > 0.0:
                                    delta += mw * (
                                        max(makespan_without(comp, a, b), max(fa, fb)) - ms_all
                                    )
                                if delta < -1e-7:
                                    taila = R[a, i + 1 : lens[a] + 2].copy()
                                    tailb = R[b, j + 1 : lens[b] + 2].copy()
                                    R[a, i + 1 : i + 1 + tailb.shape[0]] = tailb
                                    R[b, j + 1 : j + 1 + taila.shape[0]] = taila
                                    lens[a] = na
                                    lens[b] = nb_
                                    moved = True
                                    break
                            if moved:
                                _refresh(
                                    R,
                                    lens,
                                    a,
                                    T,
                                    C,
                                    E,
                                    L,
                                    S,
                                    Q,
                                    x0,
                                    ready,
                                    trivial,
                                    FE,
                                    FL,
                                    FD,
                                    FC,
                                    FQ,
                                    BE,
                                    BL,
                                    BD,
                                    BC,
                                    BQ,
                                    cost,
                                    comp,
                                )
                                _refresh(
                                    R,
                                    lens,
                                    b,
                                    T,
                                    C,
                                    E,
                                    L,
                                    S,
                                    Q,
                                    x0,
                                    ready,
                                    trivial,
                                    FE,
                                    FL,
                                    FD,
                                    FC,
                                    FQ,
                                    BE,
                                    BL,
                                    BD,
                                    BC,
                                    BQ,
                                    cost,
                                    comp,
                                )
                                ms_all = _makespan(comp)
                                improved = True
                            i += 1
        if not improved:
            break
    return n_unserved


@nb.njit(cache=True)
def construct_colony(  # type: ignore[no-untyped-def]
    T,
    C,
    E,
    L,
    S,
    Q,
    cap,
    x0,
    ready,
    trivial,
    mw,
    ends2,
    starts,
    width,
    tasks,
    tau,
    pen,
    alpha,
    cand,
    beta,
    gamma,
    q0s,
    xi,
    tau0,
    cscale,
    parallel,
    rands,
    lookahead,
):
    """One colony iteration: ant a builds with q0s[a] and rands[a] (the trail updated
    locally as it goes, as `construct`); returns the best ant as (R, lens, served, obj),
    most served first, then least objective, the earlier ant on ties.

    One call per iteration instead of one per ant: the per-call overhead of a numba
    dispatch with this many arguments was a third of an ant's cost on paper sizes."""
    m = starts.shape[0]
    R = np.zeros((m, width), dtype=np.int64)
    lens = np.zeros(m, dtype=np.int64)
    best_R = np.zeros((m, width), dtype=np.int64)
    best_lens = np.zeros(m, dtype=np.int64)
    best_served = -1
    best_obj = np.inf
    for a in range(rands.shape[0]):
        R[:, :] = 0
        R[:, 0] = starts
        R[:, 1] = ends2
        lens[:] = 0
        served = construct(
            T,
            C,
            E,
            L,
            S,
            Q,
            cap,
            x0,
            ends2,
            tasks,
            tau,
            pen,
            alpha,
            cand,
            beta,
            gamma,
            q0s[a],
            xi,
            tau0,
            cscale,
            parallel,
            rands[a],
            R,
            lens,
            lookahead,
        )
        obj, _ = solution_cost(T, C, E, L, S, Q, cap, x0, ready, trivial, mw, R, lens)
        if served > best_served or (served == best_served and obj < best_obj):
            best_served = served
            best_obj = obj
            best_R[:, :] = R
            best_lens[:] = lens
    return best_R, best_lens, best_served, best_obj


@nb.njit(cache=True)
def solution_cost(T, C, E, L, S, Q, cap, x0, ready, trivial, mw, R, lens):  # type: ignore[no-untyped-def]
    """(objective, feasible) of a whole solution."""
    total = 0.0
    ms = 0.0
    good = True
    for v in range(R.shape[0]):
        c, f, q = route_stats(R, lens, v, T, C, E, L, S, Q, x0, ready, trivial)
        total += c
        if f < 0.0 or q > cap + EPS:
            good = False
        if f > ms:
            ms = f
    return total + mw * ms, good


@nb.njit(cache=True)
def _lateness(seq, k, s, x0v, end, T, E, L, S):  # type: ignore[no-untyped-def]
    """Total window violation of start -> seq[:k] -> end, the clock running on when late."""
    t = x0v + S[s]
    prev = s
    late = 0.0
    for p in range(k + 1):
        u = end if p == k else seq[p]
        a = t + T[prev, u]
        if a > L[u] + EPS:
            late += a - L[u]
        t = a if p == k else max(a, E[u]) + S[u]
        prev = u
    return late


@nb.njit(cache=True)
def repair_route(seq, k, s, x0v, end, T, E, L, S, rand, max_kicks):  # type: ignore[no-untyped-def]
    """Reorder seq[:k] to a route with no window violation (GVNS phase 1 of da Silva & Urrutia).

    Descent on total lateness with 1-shift moves (one task moved anywhere),
    kicked by random 1-shifts when stuck.  Returns the final lateness (0 = feasible).
    """
    cur = _lateness(seq, k, s, x0v, end, T, E, L, S)
    buf = seq.copy()
    best = cur
    bestseq = seq.copy()
    ri = 0
    for kick in range(max_kicks + 1):
        improved = True
        while improved and cur > EPS:
            improved = False
            for i in range(k):
                u = seq[i]
                for j in range(k):
                    if j == i:
                        continue
                    # buf = seq with u moved from i to j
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
                    late = _lateness(buf, k, s, x0v, end, T, E, L, S)
                    if late < cur - EPS:
                        seq[:k] = buf[:k]
                        cur = late
                        improved = True
                        break
                if cur <= EPS:
                    break
        if cur < best - EPS:
            best = cur
            bestseq[:k] = seq[:k]
        if best <= EPS or kick == max_kicks:
            break
        # kick: from the best, move a few random tasks to random places
        seq[:k] = bestseq[:k]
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
        cur = _lateness(seq, k, s, x0v, end, T, E, L, S)
    seq[:k] = bestseq[:k]
    return best
