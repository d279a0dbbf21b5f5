"""Ants: route construction by the ACS rule (paper eqs. 6-7), one colony per call."""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from planner.seq.borrow import uncounted
from planner.seq.routes import solution_cost
from planner.seq.segments import BIG, EPS

LOOKAHEAD_MAX_TASKS = 30  # the look-ahead costs O(n) per candidate: small instances only


class Rule(NamedTuple):
    """The colony's constants (see planner.seq.aco and schemas.config.AcoConfig)."""

    alpha: float  # weight of the penalty in eta, eq. (6)
    beta: float  # pheromone exponent, eq. (7)
    gamma: float  # heuristic exponent, eq. (7)
    xi: float  # ACS local update rate
    tau0: float  # trail the local update pulls towards
    cscale: float  # cost units per time unit, to price waiting
    parallel: bool  # the vehicle free earliest extends (else vehicle by vehicle)


class Ant(NamedTuple):
    """One ant's progress through a build."""

    visited: np.ndarray  # (n+1,) task taken
    cur: np.ndarray  # (m,) last node of each route
    tm: np.ndarray  # (m,) time each vehicle is done at cur
    load: np.ndarray  # (m,)
    closed: np.ndarray  # (m,) nothing more fits in this route
    wbuf: np.ndarray  # (n+1,) weights of the feasible candidates
    jbuf: np.ndarray  # (n+1,) the candidates
    lost: np.ndarray  # (n+1,) tasks each candidate strands (look-ahead)


@nb.njit(cache=True)
def _new_ant(d):  # type: ignore[no-untyped-def]
    """An ant's arrays, allocated once per colony (`construct` may not allocate)."""
    m, n1 = d.x0.shape[0], d.T.shape[0]
    return Ant(np.zeros(n1, dtype=np.bool_), np.empty(m, dtype=np.int64),
               np.empty(m, dtype=np.float64), np.zeros(m, dtype=np.float64),
               np.zeros(m, dtype=np.bool_), np.empty(n1, dtype=np.float64),
               np.empty(n1, dtype=np.int64), np.empty(n1, dtype=np.int64))


@uncounted
def _start(d, ant, R, lens):  # type: ignore[no-untyped-def]
    """The ant at the vehicles' starts, nothing visited."""
    for j in range(ant.visited.shape[0]):
        ant.visited[j] = False
    for v in range(ant.cur.shape[0]):
        ant.cur[v] = R[v, 0]
        ant.tm[v] = d.x0[v] + d.S[R[v, 0]]
        ant.load[v] = 0.0
        ant.closed[v] = False
        lens[v] = 0


@uncounted
def _horizon(d):  # type: ignore[no-untyped-def]
    """The latest finite window close: normalises the slack penalty."""
    horizon = 0.0
    for t in d.tasks:
        if d.L[t] < BIG and d.L[t] > horizon:
            horizon = d.L[t]
    return horizon if horizon > 0.0 else 1.0


@uncounted
def _weigh(d, rule, ant, tau, pen, cand, horizon, v):  # type: ignore[no-untyped-def]
    """Fill ant.wbuf/jbuf with the feasible next tasks of vehicle v and their weights
    tau^beta * eta^gamma (eq. 7); returns how many.

    Eq. (6): eta = 1/d * 1/(1 + pen) with d = arc cost + waiting (scaled to cost
    units); ``pen`` is alpha * (turn penalty, or the window slack left on arrival,
    normalised) so urgent tasks are preferred. The candidate list is scanned
    first, the whole task set only when no candidate is feasible."""
    i = ant.cur[v]
    end = d.ends2[v]
    cnt = 0
    for pass_ in range(2):
        if pass_ == 1 and cnt > 0:
            break
        lim = cand.shape[1] if pass_ == 0 else d.tasks.shape[0]
        for c in range(lim):
            j = cand[i, c] if pass_ == 0 else d.tasks[c]
            if j < 0 or ant.visited[j]:
                continue
            a = ant.tm[v] + d.T[i, j]
            if a > d.L[j] + EPS:
                continue
            if ant.load[v] + d.Q[j] > d.cap + EPS:
                continue
            st = max(a, d.E[j])
            if st + d.S[j] + d.T[j, end] > d.L[end] + EPS:
                continue
            dist = d.C[i, j] + rule.cscale * (st - a) + 1e-6
            if pen[0, 0] >= 0.0:
                p = rule.alpha * pen[i, j]
            else:
                p = rule.alpha * min(d.L[j] - a, horizon) / horizon
            eta = 1.0 / dist / (1.0 + p)
            ant.wbuf[cnt] = (tau[i, j] ** rule.beta) * (eta**rule.gamma)
            ant.jbuf[cnt] = j
            cnt += 1
    return cnt


@uncounted
def _keep_least_lost(d, ant, v, cnt):  # type: ignore[no-untyped-def]
    """Look-ahead for tight windows: zero the weight of candidates that strand more tasks.

    A task is stranded by choosing j when it is reachable in its window now, no
    other open vehicle can reach it, and vehicle v can no longer reach it after
    serving j. Served-first is the objective, so the ant only picks among the
    candidates that strand the fewest (time-window look-ahead as in Beam-ACO).
    """
    T, L, tm, i = d.T, d.L, ant.tm, ant.cur[v]
    best = 1 << 30
    lost = ant.lost
    for c in range(cnt):
        j = ant.jbuf[c]
        dj = max(tm[v] + T[i, j], d.E[j]) + d.S[j]
        n_lost = 0
        for k in d.tasks:
            if ant.visited[k] or k == j or tm[v] + T[i, k] > L[k] + EPS:
                continue
            if dj + T[j, k] <= L[k] + EPS:
                continue
            if not _reachable_by_other(d, ant, v, k):
                n_lost += 1
        lost[c] = n_lost
        if n_lost < best:
            best = n_lost
    for c in range(cnt):
        if lost[c] > best:
            ant.wbuf[c] = 0.0


@uncounted
def _reachable_by_other(d, ant, v, k):  # type: ignore[no-untyped-def]
    for w in range(ant.cur.shape[0]):
        if w != v and not ant.closed[w] and ant.tm[w] + d.T[ant.cur[w], k] <= d.L[k] + EPS:
            return True
    return False


@uncounted
def _pick(wbuf, cnt, q0, r1, r2):  # type: ignore[no-untyped-def]
    """ACS pseudo-random-proportional rule: the heaviest with probability q0, else
    roulette."""
    pick = 0
    if r1 < q0:
        for c in range(1, cnt):
            if wbuf[c] > wbuf[pick]:
                pick = c
        return pick
    tot = 0.0
    for c in range(cnt):
        tot += wbuf[c]
    x = r2 * tot
    acc = 0.0
    for c in range(cnt):
        acc += wbuf[c]
        if acc >= x:
            return c
    return cnt - 1


@uncounted
def _vehicle(rule, ant, v):  # type: ignore[no-untyped-def]
    """The vehicle that extends next: the open one free earliest, or (vehicle by
    vehicle) v itself; -1 when none is left."""
    m = ant.cur.shape[0]
    if not rule.parallel:
        return v if v < m else -1
    v = -1
    for w in range(m):
        if not ant.closed[w] and (v < 0 or ant.tm[w] < ant.tm[v]):
            v = w
    return v


@uncounted
def construct(d, rule, ant, tau, pen, cand, q0, rand, R, lens, lookahead):  # type: ignore[no-untyped-def]
    """One ant (ACS rule, eq. 7) in `ant`'s arrays (`_new_ant`): fills R/lens,
    returns number of tasks served.

    ``lookahead``: among feasible candidates keep those that strand the fewest other
    tasks (`_keep_least_lost`); the solver turns it on while tasks go unserved.
    ``rand`` is read two numbers a step, cyclically.
    """
    _start(d, ant, R, lens)
    horizon = _horizon(d)
    ri = 0
    served = 0
    v = 0
    while True:
        v = _vehicle(rule, ant, v)
        if v < 0:
            break
        cnt = _weigh(d, rule, ant, tau, pen, cand, horizon, v)
        if cnt == 0:
            ant.closed[v] = True
            if not rule.parallel:
                v += 1
            continue
        if lookahead and cnt > 1:
            _keep_least_lost(d, ant, v, cnt)
        pick = _pick(ant.wbuf, cnt, q0, rand[ri], rand[ri + 1])
        ri += 2
        if ri + 2 > rand.shape[0]:
            ri = 0
        i, j = ant.cur[v], ant.jbuf[pick]
        # ACS local update keeps later ants from copying this one
        tau[i, j] = (1.0 - rule.xi) * tau[i, j] + rule.xi * rule.tau0
        ant.tm[v] = max(ant.tm[v] + d.T[i, j], d.E[j]) + d.S[j]
        ant.load[v] += d.Q[j]
        ant.visited[j] = True
        lens[v] += 1
        R[v, lens[v]] = j
        ant.cur[v] = j
        served += 1
    for w in range(R.shape[0]):
        R[w, lens[w] + 1] = d.ends2[w]
    return served


@nb.njit(cache=True)
def construct_colony(d, rule, tau, pen, cand, q0s, rands, lookahead):  # type: ignore[no-untyped-def]
    """One colony iteration: ant a builds with q0s[a] and rands[a] (the trail updated
    locally as it goes, as `construct`); returns the best ant as (R, lens, served, obj),
    most served first, then least objective, the earlier ant on ties."""
    m, width = d.starts.shape[0], d.tasks.shape[0] + 2
    R = np.zeros((m, width), dtype=np.int64)
    lens = np.zeros(m, dtype=np.int64)
    best_R = np.zeros((m, width), dtype=np.int64)
    best_lens = np.zeros(m, dtype=np.int64)
    best_served = -1
    best_obj = np.inf
    ant = _new_ant(d)
    for a in range(rands.shape[0]):
        R[:, :] = 0
        R[:, 0] = d.starts
        R[:, 1] = d.ends2
        lens[:] = 0
        served = construct(d, rule, ant, tau, pen, cand, q0s[a], rands[a], R, lens, lookahead)
        obj, _ = solution_cost(d, R, lens)
        if served > best_served or (served == best_served and obj < best_obj):
            best_served = served
            best_obj = obj
            best_R[:, :] = R
            best_lens[:] = lens
    return best_R, best_lens, best_served, best_obj


__all__ = ["LOOKAHEAD_MAX_TASKS", "Rule", "construct", "construct_colony"]
