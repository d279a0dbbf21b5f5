"""Ant colony optimisation for SeqInstance (paper sec. II.B, eqs. 5-7).

Ants build one route per vehicle with the ACS pseudo-random-proportional rule
over the allowed set (tasks still reachable inside their window, within
capacity, with the vehicle still able to reach its end in time), selection
eq. (7) p ~ tau^beta * eta^gamma (beta weights pheromone, gamma the heuristic,
as in the paper), heuristic eq. (6) eta = 1/d * 1/(1 + alpha * penalty).
The best ant of each iteration is improved by the time-window-aware local
search (``planner.seq.search``), and the pheromone follows eq. (5):
evaporation by rho and a deposit 1/F from the restart-best solution, kept inside
MAX-MIN bounds; on stagnation the pheromone is reset and the restart-best
forgotten (an MMAS restart), while the best overall is kept apart.  Routes are
built vehicle by vehicle when the objective has no makespan term (fewest
vehicles, as ACS-VRPTW), otherwise the vehicle that is free earliest extends its
route (spreads work, which a makespan rewards).

On top of the colony, each iteration also perturbs the restart-best (remove a
string or a scatter of tasks, reinsert them in random order, local search:
an iterated local search accepting ties), and while tasks are unserved a
lateness-minimising repair (``planner.seq.repair``) tries to fit them into
a route, backing off when it keeps failing.  The local search includes
inserting unserved tasks and letting one replace a served task when cheaper.

Candidate lists (``params.candidates`` nearest tasks by cost) bound each ant
step; the whole task set is scanned only when no candidate is feasible.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np

from planner.seq import entry
from planner.seq._data import Packed, from_arrays, pack, to_arrays
from planner.seq.construction import LOOKAHEAD_MAX_TASKS
from planner.seq.evaluate import to_solution
from planner.seq.instance import SeqInstance, SeqSolution
from planner.seq.segments import EPS
from planner.seq.stop import StoppingRule, kernel_flag
from schemas.config import AcoConfig

K: Any = entry  # numba dispatchers are untyped for mypy

__all__ = ["AcoSearch", "IterationInfo", "SeqResult", "solve", "warm_up"]


@dataclass(frozen=True)
class IterationInfo:
    iteration: int
    seconds: float
    best: SeqSolution
    improved: bool


@dataclass(frozen=True)
class SeqResult:
    best: SeqSolution
    # (iteration, seconds, served, cost) each time the incumbent improved
    history: tuple[tuple[int, float, int, float], ...]
    iterations: int
    seconds: float


class _Found(NamedTuple):
    """A solution with its evaluation."""

    R: np.ndarray
    lens: np.ndarray
    served: int
    obj: float

    def key(self) -> tuple[int, float]:
        return _key(self.served, self.obj)


def _key(served: int, cost: float) -> tuple[int, float]:
    return (-served, cost)


def _candidates(p: Packed, k: int) -> np.ndarray:
    """Each node's k nearest tasks by arc cost (ties by travel), -1 padded."""
    n1 = p.T.shape[0]
    tasks = p.tasks
    k = max(1, min(k, tasks.shape[0]))
    cand = np.full((n1, k), -1, dtype=np.int64)
    if tasks.shape[0] == 0:
        return cand
    sub_c = p.C[:, tasks]
    sub_t = p.T[:, tasks]
    for i in range(n1):
        idx = np.lexsort((sub_t[i], sub_c[i]))
        idx = idx[tasks[idx] != i][:k]
        cand[i, : idx.shape[0]] = tasks[idx]
    return cand


def _cost_scale(inst: SeqInstance, p: Packed) -> float:
    """Cost units per time unit (mean arc cost over mean finite travel time): prices
    waiting in the heuristic eq. (6)."""
    if inst.n_nodes <= 1:
        return 1.0
    n = inst.n_nodes
    finite = p.T[:n, :n][np.isfinite(inst.travel)]
    return float(np.mean(p.C[:n, :n])) / max(float(np.mean(finite)), 1e-12)


class _Colony:
    """The pheromone matrix and its update rules (eq. 5 with MAX-MIN bounds)."""

    def __init__(self, n1: int, tau0: float, rho: float) -> None:
        self.tau0 = tau0
        self.rho = rho
        self.tau = np.full((n1, n1), tau0)
        self.tmin = tau0 * 1e-3
        self.tmax = tau0 * 1e3

    def reset(self) -> None:
        self.tau.fill(self.tau0)

    def deposit(self, R: np.ndarray, lens: np.ndarray, quality: float) -> None:
        """Eq. (5): tau <- (1 - rho) tau + rho * quality on the best solution's arcs."""
        self.tau *= 1.0 - self.rho
        for v in range(R.shape[0]):
            row = R[v, : lens[v] + 2]
            self.tau[row[:-1], row[1:]] += self.rho * quality
        self.tmax = quality
        self.tmin = quality / (5.0 * max(2, self.tau.shape[0]))
        np.clip(self.tau, self.tmin, self.tmax, out=self.tau)

    def seed(self, R: np.ndarray, lens: np.ndarray, quality: float) -> None:
        """Warm start: bias the trail towards a previous solution's arcs."""
        for v in range(R.shape[0]):
            row = R[v, : lens[v] + 2]
            self.tau[row[:-1], row[1:]] = max(self.tau0, quality)


class AcoSearch:
    """One solve: the colony, the iterated local search on the restart-best and the
    repair of unserved tasks, around the compiled kernels (module docstring).

    The colony, the ILS and the repair work on the restart-best solution ``cur``; the
    best overall is kept apart. ``run(stop)`` iterates until ``stop`` says so."""

    def __init__(
        self,
        inst: SeqInstance,
        params: AcoConfig,
        gen: np.random.Generator,
        warm_start: Sequence[Sequence[int]] | None = None,
        on_iteration: Callable[[IterationInfo], None] | None = None,
    ) -> None:
        self.t0 = time.perf_counter()
        self.inst, self.params, self.gen = inst, params, gen
        self.warm_start, self.on_iteration = warm_start, on_iteration
        p = self.p = pack(inst)
        self.arrays = p.arrays()
        self.n_tasks = inst.n_tasks
        self.cand = _candidates(p, params.candidates)
        self.pen = (
            np.ascontiguousarray(np.pad(inst.turn_penalty, ((0, 1), (0, 1))))
            if inst.turn_penalty is not None
            else np.full((1, 1), -1.0)
        )
        self.cscale = _cost_scale(inst, p)
        self.n_rand = 2 * self.n_tasks + 4
        # every fourth ant explores with the plain random-proportional rule (q0 = 0)
        self.ant_q0 = np.array([params.q0 if a % 4 else 0.0 for a in range(params.n_ants)])
        self.small = self.n_tasks <= LOOKAHEAD_MAX_TASKS
        self.stop_flag = np.zeros(1, dtype=np.uint8)  # run(stop) takes a StopFlag's own
        # restart after this many iterations without improving the restart-best (25 by
        # default: a fresh colony on a paper-size instance mostly hits within ~15)
        self.stall_restart = max(10, params.no_improvement // 8)
        # the repair's exponential back-off (see _iterate)
        self.next_repair, self.repair_fails = 1, 0

    def _elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def _ls(self, R: np.ndarray, lens: np.ndarray, shuffle: bool = False) -> _Found:
        """Local search in place.

        ``shuffle`` randomises the order unserved tasks are reinserted in, so the
        perturbation also tries giving previously unserved tasks the first place."""
        present = np.zeros(self.p.T.shape[0], dtype=bool)
        for v in range(self.inst.n_vehicles):
            present[R[v, 1 : lens[v] + 1]] = True
        uns = np.array([t for t in self.p.tasks if not present[t]], dtype=np.int64)
        if shuffle:
            self.gen.shuffle(uns)
        left = K.local_search(*self.arrays, R, lens, uns, uns.shape[0], 10_000, self.stop_flag)
        if left and self.stop_flag[0]:
            left = self._insert_rest(R, lens)
        obj, _ = K.solution_cost(*self.arrays, R, lens)
        return _Found(R, lens, self.n_tasks - int(left), float(obj))

    def _insert_rest(self, R: np.ndarray, lens: np.ndarray) -> int:
        """Cheapest insertion of every task `R` lacks; the number left unserved.

        A hurried local search stops where it is, possibly before it placed the tasks
        it was given: a warm start of a fleet with no plans yet is empty, so a run
        hurried that early came back with nothing planned (seen on a loaded machine).
        The insertion pass does not read the flag; it is the quick path's cost."""
        present = np.zeros(self.p.T.shape[0], dtype=bool)
        for v in range(self.inst.n_vehicles):
            present[R[v, 1 : lens[v] + 1]] = True
        uns = np.array([t for t in self.p.tasks if not present[t]], dtype=np.int64)
        return int(K.insert_unserved(*self.arrays, R, lens, uns, uns.shape[0]))

    def _colony(self, tau: np.ndarray, q0s: np.ndarray, tau0: float, rands: np.ndarray,
                lookahead: bool) -> tuple[np.ndarray, np.ndarray]:
        """The best of len(q0s) ants on trail tau (eqs. 6-7), before local search."""
        prm = self.params
        R, lens, _, _ = K.construct_colony(
            *self.arrays, prm.alpha, prm.beta, prm.gamma, prm.rho, tau0, self.cscale,
            self.p.mw > 0.0, tau, self.pen, self.cand, q0s, rands, lookahead)
        return R, lens

    def _greedy(self) -> _Found:
        """The greedy ant (q0 = 1, flat trail), improved: the scale for tau0 = 1 / (n *
        F_greedy) as in ACS."""
        flat = np.ones((self.p.T.shape[0], self.p.T.shape[0]))
        R, lens = self._colony(flat, np.ones(1), 1.0, np.zeros((1, self.n_rand)), self.small)
        return self._ls(R, lens)

    def _ruin(self, cur: _Found) -> tuple[np.ndarray, np.ndarray] | None:
        """Perturbation for the iterated local search on the incumbent: remove a string
        of consecutive tasks (or scattered ones); local search reinserts them."""
        gen = self.gen
        used = np.nonzero(cur.lens > 0)[0]
        if used.shape[0] == 0:
            return None
        kmax = max(1, min(10, self.n_tasks // 4 + 1))
        k = int(gen.integers(1, kmax + 1))
        routes = from_arrays(cur.R, cur.lens)
        if gen.random() < 0.7:
            v = int(used[gen.integers(used.shape[0])])
            i = int(gen.integers(cur.lens[v]))
            del routes[v][i : i + k]
        else:
            for _ in range(k):
                busy = [w for w in range(len(routes)) if routes[w]]
                if not busy:
                    break
                v = busy[int(gen.integers(len(busy)))]
                del routes[v][int(gen.integers(len(routes[v])))]
        return self._feasible(routes)

    def _feasible(self, routes: list[list[int]]) -> tuple[np.ndarray, np.ndarray] | None:
        R, lens = to_arrays(self.p, self.inst.starts, routes)
        _, ok = K.solution_cost(*self.arrays, R, lens)
        return (R, lens) if ok else None

    def _repair(self, cur: _Found, kicks: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Fit unserved tasks into one route by minimising lateness (for tight windows):
        all of them, else one at a time, route by route; the first that fits."""
        p = self.p
        routes = from_arrays(cur.R, cur.lens)
        present = {j for r in routes for j in r}
        missing = [int(t) for t in p.tasks if int(t) not in present]
        groups = ([missing] if len(missing) > 1 else []) + [[u] for u in missing]
        for v in range(self.inst.n_vehicles):
            load = sum(float(p.Q[j]) for j in routes[v])
            for group in groups:
                if load + sum(float(p.Q[j]) for j in group) > p.cap + EPS:
                    continue
                seq = self._merged(routes[v], group)
                late = K.repair_route(*self.arrays, seq, seq.shape[0], v, self.gen.random(64),
                                      kicks)
                if late <= EPS:
                    new = [list(r) for r in routes]
                    new[v] = [int(x) for x in seq]
                    fixed = self._feasible(new)
                    if fixed is not None:
                        return fixed
        return None

    def _merged(self, route: list[int], extra: list[int]) -> np.ndarray:
        """`extra` merged into `route` by latest time, keeping the route's own order."""
        L = self.p.L
        extra = sorted(extra, key=lambda j: float(L[j]))
        seq: list[int] = []
        a = 0
        for j in route:
            while a < len(extra) and L[extra[a]] <= L[j]:
                seq.append(extra[a])
                a += 1
            seq.append(j)
        seq += extra[a:]
        return np.array(seq, dtype=np.int64)

    def _start(self, stop: StoppingRule) -> tuple[_Found, _Found | None]:
        """(best to start from, the improved warm start or None)."""
        warm = None
        if self.warm_start is not None:
            wR, wlens = _warm_arrays(self.inst, self.p, self.warm_start)
            found = self._ls(wR, wlens)
            warm = _Found(wR.copy(), wlens.copy(), found.served, found.obj)
            if stop(0, self._elapsed(), warm.key()):
                # Told to stop already (a hurried dispatcher run): the greedy ant's local
                # search costs as much as the warm start's (~6 s each at 200 robots x
                # 1,000 tasks).
                return warm, warm
            greedy = self._greedy()
            # the warm start's own arrays (R, lens), as local search left them
            return (found if warm.key() < greedy.key() else greedy), warm
        return self._greedy(), None

    def _iterate(self, it: int, cur: _Found | None) -> tuple[_Found, bool]:
        """One iteration on the restart-best `cur`: colony, ILS, repair. Returns the
        new restart-best and whether it improved."""
        prm = self.params
        # While tasks go unserved the ants look ahead at windows they would close
        # (served first is the objective); once all are served, cost alone guides.
        look = self.small and (cur is None or cur.served < self.n_tasks)
        R, lens = self._colony(self.colony.tau, self.ant_q0, self.colony.tau0,
                               self.gen.random((prm.n_ants, self.n_rand)), look)
        ant = self._ls(R, lens)
        improved = cur is None or ant.key() < cur.key()
        if improved:
            cur = ant
        assert cur is not None
        # iterated local search on the restart-best (ruin and recreate); ties are taken
        # to drift
        pert = self._ruin(cur)
        if pert is not None:
            found = self._ls(*pert, shuffle=True)
            if found.key() <= cur.key():
                improved = improved or found.key() < cur.key()
                cur = found
        if cur.served < self.n_tasks and it >= self.next_repair:
            # exponential back-off: where tasks are infeasible for good, stop paying for it
            fixed = self._repair(cur, 10)
            self.repair_fails = 0 if fixed is not None else self.repair_fails + 1
            self.next_repair = it + 10 * 2 ** min(self.repair_fails, 8)
            if fixed is not None:
                found = self._ls(*fixed)
                if found.key() < cur.key():
                    improved = True
                    cur = found
        return cur, improved

    def run(self, stop: StoppingRule) -> SeqResult:
        """Iterate until ``stop`` says so; the best found, with its history.

        A `StopFlag` among the rules also cuts a local search short (`kernel_flag`)."""
        flag = kernel_flag(stop)
        if flag is not None:
            self.stop_flag = flag
        best, warm = self._start(stop)
        scale = max(abs(best.obj), 1e-9)
        self.colony = _Colony(self.p.T.shape[0], 1.0 / (max(self.n_tasks, 1) * scale),
                              self.params.rho)
        if warm is not None:
            self.colony.seed(best.R, best.lens, 1.0 / scale)
        history = [(0, self._elapsed(), best.served, best.obj)]
        # A restart (MMAS reinitialisation) resets the trail, and every other one also
        # forgets ``cur``.  Small tight instances have deep local optima that the ILS
        # keeps drifting around, while a fresh colony finds the optimum within a few
        # iterations a good share of the time (benchmarks/paper_sizes.py: the 12 x 2
        # misses went away); large instances gain more from going on improving the best
        # (Solomon 100 got worse with every restart fresh), hence the alternation.
        cur: _Found | None = best
        since = restarts = it = 0
        while self.n_tasks > 0 and not stop(it, self._elapsed(), best.key()):
            it += 1
            cur, cur_improved = self._iterate(it, cur)
            improved = cur.key() < best.key()
            if improved:
                best = cur
                history.append((it, self._elapsed(), best.served, best.obj))
            since = 0 if cur_improved else since + 1
            self.colony.deposit(cur.R, cur.lens, 1.0 / max(abs(cur.obj), 1e-9 * scale))
            if since >= self.stall_restart:
                self.colony.reset()
                restarts += 1
                cur = None if restarts % 2 else best
                since = 0
            if self.on_iteration is not None:
                self.on_iteration(IterationInfo(
                    it, self._elapsed(), to_solution(self.inst, from_arrays(best.R, best.lens)),
                    improved))
        if warm is not None and not _worth_switching(warm.served, warm.obj, best.served,
                                                     best.obj, self.params.switch_gain):
            best = warm
        sol = to_solution(self.inst, from_arrays(best.R, best.lens))
        return SeqResult(best=sol, history=tuple(history), iterations=it,
                         seconds=self._elapsed())


def solve(
    inst: SeqInstance,
    stop: StoppingRule,
    rng: np.random.Generator | int,
    params: AcoConfig | None = None,
    warm_start: Sequence[Sequence[int]] | None = None,
    on_iteration: Callable[[IterationInfo], None] | None = None,
    insert_only: bool = False,
) -> SeqResult:
    """Best routes found before ``stop`` says so; objective lexicographic (served, cost).

    Deterministic for a given seed when ``stop`` does not look at the clock. With
    ``insert_only`` the warm start's routes stay as they are (cut where infeasible) and
    the other tasks go to their cheapest feasible places, one by one: no search.
    """
    params = params or AcoConfig()
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    if insert_only:
        t0 = time.perf_counter()
        warm = warm_start or [[] for _ in range(inst.n_vehicles)]
        return _insertion(inst, pack(inst), warm, t0)
    return AcoSearch(inst, params, gen, warm_start, on_iteration).run(stop)


def _insertion(inst: SeqInstance, p: Packed, warm: Sequence[Sequence[int]], t0: float
               ) -> SeqResult:
    """`solve(..., insert_only=True)`: the warm start plus cheapest insertions."""
    R, lens = _warm_arrays(inst, p, warm)
    present = np.zeros(p.T.shape[0], dtype=bool)
    for v in range(inst.n_vehicles):
        present[R[v, 1 : lens[v] + 1]] = True
    uns = np.array([t for t in p.tasks if not present[t]], dtype=np.int64)
    K.insert_unserved(*p.arrays(), R, lens, uns, uns.shape[0])
    served = sum(int(n) for n in lens[: inst.n_vehicles])
    obj, _ = K.solution_cost(*p.arrays(), R, lens)
    seconds = time.perf_counter() - t0
    return SeqResult(best=to_solution(inst, from_arrays(R, lens)),
                     history=((0, seconds, served, float(obj)),), iterations=0,
                     seconds=seconds)


def _worth_switching(warm_served: int, warm_obj: float, served: int, obj: float,
                     gain: float) -> bool:
    """A solution replaces the warm start when it serves more tasks, or as many at an
    objective lower by more than `gain` (relative)."""
    if served != warm_served:
        return served > warm_served
    return obj < warm_obj - gain * abs(warm_obj)


def _warm_arrays(
    inst: SeqInstance, p: Packed, warm: Sequence[Sequence[int]]
) -> tuple[np.ndarray, np.ndarray]:
    """Previous routes cut to what is still feasible (unknown/duplicate tasks dropped)."""
    if len(warm) != inst.n_vehicles:
        raise ValueError(f"warm_start: expected {inst.n_vehicles} routes, got {len(warm)}")
    task_set = set(int(t) for t in inst.tasks)
    seen: set[int] = set()
    routes: list[list[int]] = []
    for r in warm:
        keep = []
        for j in r:
            j = int(j)
            if j in task_set and j not in seen:
                keep.append(j)
                seen.add(j)
        routes.append(keep)
    # drop visits from the point a route stops being feasible; local search reinserts them
    for v, r in enumerate(routes):
        while r:
            R, lens = to_arrays(p, inst.starts, routes)
            _, f, q = K.route_stats(*p.arrays(), R, lens, v)
            if f >= 0.0 and q <= p.cap + EPS:
                break
            r.pop()
    return to_arrays(p, inst.starts, routes)


def warm_up() -> None:
    """Load (or compile, the first time after install) the numba kernels.

    The first solve in a process otherwise pays ~0.5 s of cache loading, or tens
    of seconds of compilation on a fresh install; services call this at start.
    """
    d = np.array([[0.0, 1.0, 2.0], [1.0, 0.0, 1.0], [2.0, 1.0, 0.0]])
    inst = SeqInstance(
        travel=d,
        cost=d,
        earliest=np.zeros(3),
        latest=np.full(3, 9.0),
        service=np.zeros(3),
        starts=np.array([0]),
        ready=np.array([0.0]),
        ends=np.array([0]),
        tasks=np.array([1, 2]),
        demand=np.ones(3),
        capacity=5.0,
        makespan_weight=0.1,
    )
    from planner.seq.stop import MaxIterations

    solve(inst, MaxIterations(2), 0)
    solve(inst, MaxIterations(2), 0, warm_start=[[1]], insert_only=True)
    # a task no route can reach in time: the repair kernel runs too
    late = np.array([9.0, 9.0, 0.5])
    solve(replace(inst, latest=late), MaxIterations(2), 0)
