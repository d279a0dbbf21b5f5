"""Ant colony optimisation for SeqInstance (paper sec. II.B, eqs. 5-7).

Ants build one route per vehicle with the ACS pseudo-random-proportional rule
over the allowed set (tasks still reachable inside their window, within
capacity, with the vehicle still able to reach its end in time), selection
eq. (7) p ~ tau^beta * eta^gamma (beta weights pheromone, gamma the heuristic,
as in the paper), heuristic eq. (6) eta = 1/d * 1/(1 + alpha * penalty).
The best ant of each iteration is improved by the time-window-aware local
search (``_kernels.local_search``), and the pheromone follows eq. (5):
evaporation by rho and a deposit 1/F from the restart-best solution, kept inside
MAX-MIN bounds; on stagnation the pheromone is reset and the restart-best
forgotten (an MMAS restart), while the best overall is kept apart.  Routes are
built vehicle by vehicle when the objective has no makespan term (fewest
vehicles, as ACS-VRPTW), otherwise the vehicle that is free earliest extends its
route (spreads work, which a makespan rewards).

On top of the colony, each iteration also perturbs the restart-best (remove a
string or a scatter of tasks, reinsert them in random order, local search:
an iterated local search accepting ties), and while tasks are unserved a
lateness-minimising repair (``_kernels.repair_route``) tries to fit them into
a route, backing off when it keeps failing.  The local search includes
inserting unserved tasks and letting one replace a served task when cheaper.

Candidate lists (``params.candidates`` nearest tasks by cost) bound each ant
step; the whole task set is scanned only when no candidate is feasible.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.seq import _kernels
from planner.seq._data import Packed, empty_routes, from_arrays, pack, to_arrays
from planner.seq.evaluate import to_solution
from planner.seq.instance import SeqInstance, SeqSolution
from planner.seq.stop import StoppingRule
from schemas.config import AcoConfig

K: Any = _kernels  # numba dispatchers are untyped for mypy

__all__ = ["IterationInfo", "SeqResult", "solve", "warm_up"]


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


def _key(served: int, cost: float) -> tuple[int, float]:
    return (-served, cost)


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
    t0 = time.perf_counter()
    params = params or AcoConfig()
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    p = pack(inst)
    if insert_only:
        return _insertion(inst, p, warm_start or [[] for _ in range(inst.n_vehicles)], t0)
    ca = p.costargs()
    m = inst.n_vehicles
    n_tasks = inst.n_tasks
    cand = _candidates(p, params.candidates)
    pen = (
        np.ascontiguousarray(np.pad(inst.turn_penalty, ((0, 1), (0, 1))))
        if inst.turn_penalty is not None
        else np.full((1, 1), -1.0)
    )
    parallel = p.mw > 0.0
    cscale = (
        float(np.mean(p.C[: inst.n_nodes, : inst.n_nodes]))
        / max(float(np.mean(p.T[: inst.n_nodes, : inst.n_nodes][np.isfinite(inst.travel)])), 1e-12)
        if inst.n_nodes > 1
        else 1.0
    )
    n_rand = 2 * n_tasks + 4
    # every fourth ant explores with the plain random-proportional rule (q0 = 0)
    ant_q0 = np.array([params.q0 if a % 4 else 0.0 for a in range(params.n_ants)])

    def ls(R: np.ndarray, lens: np.ndarray, shuffle: bool = False) -> tuple[int, float]:
        """Local search in place, returns (served, objective).

        ``shuffle`` randomises the order unserved tasks are reinserted in, so the
        perturbation also tries giving previously unserved tasks the first place."""
        present = np.zeros(p.T.shape[0], dtype=bool)
        for v in range(m):
            present[R[v, 1 : lens[v] + 1]] = True
        uns = np.array([t for t in p.tasks if not present[t]], dtype=np.int64)
        if shuffle:
            gen.shuffle(uns)
        left = K.local_search(
            p.T,
            p.C,
            p.E,
            p.L,
            p.S,
            p.Q,
            p.cap,
            p.x0,
            p.ready,
            p.ends2,
            p.trivial,
            p.mw,
            R,
            lens,
            uns,
            uns.shape[0],
            10_000,
        )
        obj, _ = K.solution_cost(*ca, R, lens)
        return n_tasks - int(left), float(obj)

    def build(
        tau: np.ndarray, q0: float, tau0: float, rand: np.ndarray, lookahead: bool = False
    ) -> tuple[np.ndarray, np.ndarray, int, float]:
        R, lens = empty_routes(p, inst.starts)
        served = K.construct(
            p.T,
            p.C,
            p.E,
            p.L,
            p.S,
            p.Q,
            p.cap,
            p.x0,
            p.ends2,
            p.tasks,
            tau,
            pen,
            params.alpha,
            cand,
            params.beta,
            params.gamma,
            q0,
            params.rho,
            tau0,
            cscale,
            parallel,
            rand,
            R,
            lens,
            lookahead,
        )
        obj, _ = K.solution_cost(*ca, R, lens)
        return R, lens, int(served), float(obj)

    def ruin(R: np.ndarray, lens: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Perturbation for the iterated local search on the incumbent: remove a string
        of consecutive tasks (or scattered ones); local search reinserts them."""
        R = R.copy()
        lens = lens.copy()
        used = np.nonzero(lens > 0)[0]
        if used.shape[0] == 0:
            return None
        kmax = max(1, min(10, n_tasks // 4 + 1))
        k = int(gen.integers(1, kmax + 1))
        routes = from_arrays(R, lens)
        if gen.random() < 0.7:
            v = int(used[gen.integers(used.shape[0])])
            i = int(gen.integers(lens[v]))
            del routes[v][i : i + k]
        else:
            for _ in range(k):
                busy = [w for w in range(m) if routes[w]]
                if not busy:
                    break
                v = busy[int(gen.integers(len(busy)))]
                del routes[v][int(gen.integers(len(routes[v])))]
        R, lens = to_arrays(p, inst.starts, routes)
        _, ok = K.solution_cost(*ca, R, lens)
        return (R, lens) if ok else None

    def repair(R: np.ndarray, lens: np.ndarray, kicks: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Fit unserved tasks into one route by minimising lateness (for tight windows)."""
        routes = from_arrays(R, lens)
        present = {j for r in routes for j in r}
        missing = [int(t) for t in p.tasks if int(t) not in present]
        for v in range(m):
            load = sum(float(p.Q[j]) for j in routes[v])
            for group in ([missing] if len(missing) > 1 else []) + [[u] for u in missing]:
                if load + sum(float(p.Q[j]) for j in group) > p.cap + K.EPS:
                    continue
                # merge by latest time, keeping the route's own order
                extra = sorted(group, key=lambda j: float(p.L[j]))
                seq: list[int] = []
                a = 0
                for j in routes[v]:
                    while a < len(extra) and p.L[extra[a]] <= p.L[j]:
                        seq.append(extra[a])
                        a += 1
                    seq.append(j)
                seq += extra[a:]
                arr = np.array(seq, dtype=np.int64)
                late = K.repair_route(
                    arr,
                    arr.shape[0],
                    int(inst.starts[v]),
                    float(p.x0[v]),
                    int(p.ends2[v]),
                    p.T,
                    p.E,
                    p.L,
                    p.S,
                    gen.random(64),
                    kicks,
                )
                if late <= K.EPS:
                    new = [list(r) for r in routes]
                    new[v] = [int(x) for x in arr]
                    R2, l2 = to_arrays(p, inst.starts, new)
                    _, ok = K.solution_cost(*ca, R2, l2)
                    if ok:
                        return R2, l2
        return None

    small = n_tasks <= K.LOOKAHEAD_MAX_TASKS
    warm: tuple[np.ndarray, np.ndarray, int, float] | None = None
    if warm_start is not None:
        wR, wlens = _warm_arrays(inst, p, warm_start)
        ws, wo = ls(wR, wlens)
        warm = (wR.copy(), wlens.copy(), ws, wo)
    if warm is not None and stop(0, time.perf_counter() - t0, _key(warm[2], warm[3])):
        # Told to stop already (a hurried dispatcher run): the greedy ant's local search
        # costs as much as the warm start's (~6 s each at 200 robots x 1,000 tasks).
        best_R, best_lens, best_served, best_obj = warm
    else:
        # greedy ant (q0 = 1, flat trail) gives the scale for tau0 = 1 / (n * F_greedy)
        # as in ACS
        flat = np.ones((p.T.shape[0], p.T.shape[0]))
        gR, glens, gserved, gobj = build(flat, 1.0, 1.0, np.zeros(n_rand), small)
        gserved, gobj = ls(gR, glens)
        best_R, best_lens, best_served, best_obj = gR, glens, gserved, gobj
        if warm is not None and _key(warm[2], warm[3]) < _key(best_served, best_obj):
            best_R, best_lens, best_served, best_obj = wR, wlens, warm[2], warm[3]
    scale = max(abs(best_obj), 1e-9)
    colony = _Colony(p.T.shape[0], 1.0 / (max(n_tasks, 1) * scale), params.rho)
    if warm_start is not None:
        colony.seed(best_R, best_lens, 1.0 / scale)
    history: list[tuple[int, float, int, float]] = [
        (0, time.perf_counter() - t0, best_served, best_obj)
    ]
    # The colony, the ILS and the repair work on the restart-best solution ``cur``; the
    # best overall is kept apart.  A restart (MMAS reinitialisation) resets the trail,
    # and every other one also forgets ``cur``.  Small tight instances have deep local
    # optima that the ILS keeps drifting around, while a fresh colony finds the optimum
    # within a few iterations a good share of the time (benchmarks/paper_sizes.py: the
    # 12 x 2 misses went away); large instances gain more from going on improving the
    # best (Solomon 100 got worse with every restart fresh), hence the alternation.
    cur: tuple[np.ndarray, np.ndarray, int, float] | None = (
        best_R,
        best_lens,
        best_served,
        best_obj,
    )
    # restart after this many iterations without improving the restart-best (25 by
    # default: a fresh colony on a paper-size instance mostly hits within ~15)
    stall_restart = max(10, params.no_improvement // 8)
    since = 0
    restarts = 0
    it = 0
    next_repair = 1
    repair_fails = 0
    while n_tasks > 0 and not stop(it, time.perf_counter() - t0, _key(best_served, best_obj)):
        it += 1
        # While tasks go unserved the ants look ahead at windows they would close
        # (served first is the objective); once all are served, cost alone guides.
        look = small and (cur is None or cur[2] < n_tasks)
        R, lens, _, _ = K.construct_colony(
            *ca,
            p.ends2,
            inst.starts,
            p.width,
            p.tasks,
            colony.tau,
            pen,
            params.alpha,
            cand,
            params.beta,
            params.gamma,
            ant_q0,
            params.rho,
            colony.tau0,
            cscale,
            parallel,
            gen.random((params.n_ants, n_rand)),
            look,
        )
        served, obj = ls(R, lens)
        cur_improved = cur is None or _key(served, obj) < _key(cur[2], cur[3])
        if cur_improved:
            cur = (R, lens, served, obj)
        assert cur is not None
        # iterated local search on the restart-best (ruin and recreate); ties are taken
        # to drift
        pert = ruin(cur[0], cur[1])
        if pert is not None:
            ps, po = ls(*pert, shuffle=True)
            if _key(ps, po) <= _key(cur[2], cur[3]):
                cur_improved = cur_improved or _key(ps, po) < _key(cur[2], cur[3])
                cur = (pert[0], pert[1], ps, po)
        if cur[2] < n_tasks and it >= next_repair:
            # exponential back-off: where tasks are infeasible for good, stop paying for it
            fixed = repair(cur[0], cur[1], 10)
            repair_fails = 0 if fixed is not None else repair_fails + 1
            next_repair = it + 10 * 2 ** min(repair_fails, 8)
            if fixed is not None:
                fs, fo = ls(*fixed)
                if _key(fs, fo) < _key(cur[2], cur[3]):
                    cur_improved = True
                    cur = (fixed[0], fixed[1], fs, fo)
        improved = _key(cur[2], cur[3]) < _key(best_served, best_obj)
        if improved:
            best_R, best_lens, best_served, best_obj = cur
            history.append((it, time.perf_counter() - t0, best_served, best_obj))
        since = 0 if cur_improved else since + 1
        colony.deposit(cur[0], cur[1], 1.0 / max(abs(cur[3]), 1e-9 * scale))
        if since >= stall_restart:
            colony.reset()
            restarts += 1
            cur = None if restarts % 2 else (best_R, best_lens, best_served, best_obj)
            since = 0
        if on_iteration is not None:
            on_iteration(
                IterationInfo(
                    it,
                    time.perf_counter() - t0,
                    to_solution(inst, from_arrays(best_R, best_lens)),
                    improved,
                )
            )
    if warm is not None and not _worth_switching(warm[2], warm[3], best_served, best_obj,
                                                 params.switch_gain):
        best_R, best_lens = warm[0], warm[1]
    sol = to_solution(inst, from_arrays(best_R, best_lens))
    return SeqResult(
        best=sol, history=tuple(history), iterations=it, seconds=time.perf_counter() - t0
    )


def _insertion(inst: SeqInstance, p: Packed, warm: Sequence[Sequence[int]], t0: float
               ) -> SeqResult:
    """`solve(..., insert_only=True)`: the warm start plus cheapest insertions."""
    R, lens = _warm_arrays(inst, p, warm)
    present = np.zeros(p.T.shape[0], dtype=bool)
    for v in range(inst.n_vehicles):
        present[R[v, 1 : lens[v] + 1]] = True
    uns = np.array([t for t in p.tasks if not present[t]], dtype=np.int64)
    K.insert_unserved(p.T, p.C, p.E, p.L, p.S, p.Q, p.cap, p.x0, p.ready, p.trivial,
                      p.mw, R, lens, uns, uns.shape[0])
    served = sum(int(n) for n in lens[: inst.n_vehicles])
    obj, _ = K.solution_cost(*p.costargs(), R, lens)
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
            _, f, q = K.route_stats(
                R, lens, v, p.T, p.C, p.E, p.L, p.S, p.Q, p.x0, p.ready, p.trivial
            )
            if f >= 0.0 and q <= p.cap + K.EPS:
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
