"""Sequencing core: independent checker, exact DP vs brute force, ACO optimality, determinism."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from planner.errors import PlannerError, ProblemError
from planner.seq import (
    FirstOf,
    MaxIterations,
    MaxRuntime,
    NoImprovement,
    SeqInstance,
    SeqSolution,
    StopFlag,
    StopWhen,
    check_solution,
    evaluate,
    solve,
    unserved_reasons,
    warm_up,
)
from planner.seq.exact import solve_exact
from schemas.config import AcoConfig


def random_instance(
    seed: int,
    n_tasks: int = 5,
    m: int = 1,
    mw: float = 0.0,
    open_routes: bool = False,
    capacity: float | None = None,
    tight: float = 15.0,
) -> SeqInstance:
    rng = np.random.default_rng(seed)
    n = n_tasks + m
    xy = rng.random((n, 2)) * 10
    d = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    e = rng.random(n) * 20
    ell = e + rng.random(n) * tight
    e[:m], ell[:m] = 0.0, 200.0
    return SeqInstance(
        travel=d,
        cost=d * (1.0 + rng.random((n, n)) * 0.2),  # cost differs from time on purpose
        earliest=e,
        latest=ell,
        service=np.r_[np.zeros(m), np.ones(n_tasks)],
        starts=np.arange(m),
        ready=rng.random(m) * 3,
        ends=np.full(m, -1) if open_routes else np.arange(m),
        tasks=np.arange(m, n),
        demand=None if capacity is None else np.r_[np.zeros(m), np.ones(n_tasks)],
        capacity=capacity,
        makespan_weight=mw,
    )


def brute_force(inst: SeqInstance) -> tuple[int, float]:
    """Best (served, cost) over every assignment and order, via check_solution."""
    tasks = [int(t) for t in inst.tasks]
    m = inst.n_vehicles
    best = (0, np.inf)
    for assign in itertools.product(range(-1, m), repeat=len(tasks)):
        groups = [[t for t, a in zip(tasks, assign, strict=True) if a == v] for v in range(m)]
        for orders in itertools.product(*(itertools.permutations(g) for g in groups)):
            ok, cost, served = check_solution(inst, [list(o) for o in orders])
            if ok and (served > best[0] or (served == best[0] and cost < best[1] - 1e-9)):
                best = (served, cost)
    return best


CASES = [
    dict(seed=1),
    dict(seed=2, tight=6.0),
    dict(seed=3, m=2, mw=0.5),
    dict(seed=4, m=2, open_routes=True, mw=0.2),
    dict(seed=5, m=2, capacity=3.0),
]


@pytest.mark.parametrize("case", CASES)
def test_exact_matches_brute_force(case: dict) -> None:
    """The DP optimum equals exhaustive enumeration scored by the independent checker."""
    inst = random_instance(n_tasks=5, **case)
    ex = solve_exact(inst)
    served, cost = brute_force(inst)
    assert ex.served == served
    assert ex.cost == pytest.approx(cost, abs=1e-7)
    ok, c2, s2 = check_solution(inst, ex.routes)
    assert ok and s2 == served and c2 == pytest.approx(ex.cost)


@pytest.mark.parametrize("case", CASES + [dict(seed=6, m=3, mw=0.3), dict(seed=7, tight=4.0)])
def test_aco_finds_the_optimum_on_tiny_instances(case: dict) -> None:
    """ACO reaches the exact optimum (served, cost) on tiny instances."""
    inst = random_instance(n_tasks=7, **case)
    ex = solve_exact(inst)
    res = solve(inst, MaxIterations(40), 0)
    assert res.best.feasible
    assert res.best.served == ex.served
    assert res.best.cost == pytest.approx(ex.cost, rel=1e-9, abs=1e-7)
    ok, cost, served = check_solution(inst, res.best.routes)
    assert ok and served == res.best.served and cost == pytest.approx(res.best.cost)
    assert len(res.best.unserved) == inst.n_tasks - res.best.served


def test_evaluate_agrees_with_independent_checker() -> None:
    """evaluate() and check_solution() agree on cost and feasibility of random routes."""
    rng = np.random.default_rng(0)
    for seed in range(30):
        inst = random_instance(
            seed,
            n_tasks=6,
            m=2,
            mw=0.3 * (seed % 2),
            open_routes=seed % 3 == 0,
            capacity=4.0 if seed % 4 == 0 else None,
        )
        perm = [int(t) for t in rng.permutation(inst.tasks)[: rng.integers(0, 7)]]
        cut = int(rng.integers(0, len(perm) + 1))
        routes = [perm[:cut], perm[cut:]]
        ev = evaluate(inst, routes)
        ok, cost, _ = check_solution(inst, routes)
        assert ev.feasible == ok
        assert ev.cost == pytest.approx(cost)


def test_same_seed_same_answer() -> None:
    """Two runs with the same seed and an iteration stop give identical results."""
    inst = random_instance(11, n_tasks=12, m=2, mw=0.1, tight=30.0)
    a = solve(inst, MaxIterations(15), 42)
    b = solve(inst, MaxIterations(15), np.random.default_rng(42))
    assert a.best == b.best
    assert [h[2:] for h in a.history] == [h[2:] for h in b.history]


def test_unreachable_task_is_unserved() -> None:
    """A task whose window closes before any vehicle can reach it is reported unserved."""
    n = 4
    d = np.array([[0, 5, 5, 50], [5, 0, 5, 50], [5, 5, 0, 50], [50, 50, 50, 0]], float)
    inst = SeqInstance(
        travel=d,
        cost=d,
        earliest=np.zeros(n),
        latest=np.array([1000, 100, 100, 10.0]),
        service=np.zeros(n),
        starts=[0],
        ready=[0.0],
        ends=[0],
        tasks=[1, 2, 3],
    )
    res = solve(inst, MaxIterations(5), 0)
    assert res.best.unserved == (3,)
    assert res.best.served == 2 and res.best.feasible
    assert solve_exact(inst).unserved == (3,)
    assert unserved_reasons(inst, res.best)[3].startswith("window")
    d2 = d.copy()
    d2[:, 3] = np.inf
    inst2 = SeqInstance(
        travel=d2,
        cost=d2,
        earliest=np.zeros(n),
        latest=np.array([1000, 100, 100, 1000.0]),
        service=np.zeros(n),
        starts=[0],
        ready=[0.0],
        ends=[0],
        tasks=[1, 2, 3],
    )
    res2 = solve(inst2, MaxIterations(3), 0)
    assert res2.best.unserved == (3,) and res2.best.feasible
    assert unserved_reasons(inst2, res2.best)[3].startswith("unreachable")


def test_warm_start_and_callbacks() -> None:
    """A warm start is never lost; on_iteration sees every iteration; NoImprovement stops."""
    inst = random_instance(8, n_tasks=7, m=2, mw=0.2)
    ex = solve_exact(inst)
    seen: list[int] = []
    res = solve(
        inst,
        FirstOf(MaxIterations(500), NoImprovement(5)),
        3,
        warm_start=[list(r) for r in ex.routes],
        on_iteration=lambda info: seen.append(info.iteration),
    )
    assert res.best.cost == pytest.approx(ex.cost)
    assert seen == list(range(1, res.iterations + 1)) and res.iterations < 500
    # a warm start with an unknown task and a duplicate is cleaned, not an error
    res2 = solve(
        inst, MaxIterations(0), 0, warm_start=[[99, int(inst.tasks[0])], [int(inst.tasks[0])]]
    )
    assert res2.best.feasible


def test_instance_validation_names_the_field() -> None:
    """Malformed instances raise ProblemError naming what is wrong."""
    d = np.zeros((3, 3))
    good = dict(
        travel=d,
        cost=d,
        earliest=np.zeros(3),
        latest=np.ones(3),
        service=np.zeros(3),
        starts=[0],
        ready=[0.0],
        ends=[0],
        tasks=[1, 2],
    )
    SeqInstance(**good)  # type: ignore[arg-type]
    for change, word in [
        (dict(cost=np.zeros((2, 2))), "cost"),
        (dict(latest=np.array([1.0, -1.0, 1.0])), "window"),
        (dict(tasks=[1, 5]), "tasks"),
        (dict(tasks=[0, 1]), "start"),
        (dict(demand=np.ones(3)), "capacity"),
        (dict(ends=[7]), "ends"),
    ]:
        with pytest.raises(ProblemError, match=word):
            SeqInstance(**(good | change))  # type: ignore[arg-type]
    with pytest.raises(PlannerError):
        solve_exact(random_instance(0, n_tasks=25))


def test_stopping_rules() -> None:
    """MaxRuntime(0) stops before the first iteration; NoImprovement counts stale iterations."""
    inst = random_instance(9, n_tasks=6)
    res = solve(inst, MaxRuntime(0.0), 0)
    assert res.iterations == 0 and res.best.feasible
    rule = NoImprovement(2)
    assert [rule(i, 0.0, (-3, 10.0)) for i in range(4)] == [False, False, True, True]
    assert rule(0, 0.0, (-3, 10.0)) is False  # iteration 0 starts a new run
    both = FirstOf(MaxIterations(5), MaxRuntime(1e9))
    assert not both(4, 0.0, (0, 0.0)) and both(5, 0.0, (0, 0.0))
    warm_up()


@pytest.mark.parametrize(("seed", "m"), [(0, 1), (1, 2), (3, 2)])
def test_aco_optimal_on_paper_sized_instances(seed: int, m: int) -> None:
    """Paper-like: 20 tasks on a 20 m map, windows inside [5 s, 30 s]; ACO meets the DP optimum."""
    rng = np.random.default_rng(seed)
    nt = 20
    n = nt + m
    xy = rng.random((n, 2)) * 20
    d = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    e = rng.uniform(5, 25, n)
    ell = np.minimum(e + rng.uniform(2, 10, n), 30)
    e[:m], ell[:m] = 0.0, 1e9
    inst = SeqInstance(
        travel=d,
        cost=d,
        earliest=e,
        latest=ell,
        service=np.r_[np.zeros(m), np.ones(nt)],
        starts=np.arange(m),
        ready=np.zeros(m),
        ends=np.full(m, -1),
        tasks=np.arange(m, n),
        makespan_weight=0.2,
    )
    ex = solve_exact(inst)
    res = solve(inst, MaxIterations(60), seed)
    assert (res.best.served, res.best.cost) == (ex.served, pytest.approx(ex.cost))


def test_a_solution_replaces_the_warm_start_only_for_a_gain_worth_the_change() -> None:
    """`switch_gain`: at equal tasks served, the warm start (after local search) is kept
    unless the best found is lower by more than the gain; with no gain asked, the best
    wins. Over 40 seeded instances both happen (gains of 0.35 % to 17.7 % were seen)."""
    kept = switched = 0
    for seed in range(40):
        inst = random_instance(seed, n_tasks=12, m=3, mw=0.2, open_routes=True, tight=60.0)
        tasks = [int(t) for t in inst.tasks]
        warm = [tasks[0::3], tasks[1::3], tasks[2::3]]

        def run(gain: float, inst: SeqInstance = inst, warm: list[list[int]] = warm) -> SeqSolution:
            return solve(inst, MaxIterations(1), 1, params=AcoConfig(switch_gain=gain),
                         warm_start=warm).best

        never, free, mid = run(1.0), run(0.0), run(0.02)
        if free.routes == never.routes or len(free.unserved) != len(never.unserved):
            continue
        assert free.cost < never.cost
        if free.cost < never.cost * (1 - 0.02):
            assert mid.routes == free.routes
            switched += 1
        else:
            assert mid.routes == never.routes
            kept += 1
    assert kept and switched


def test_a_run_stopped_before_it_starts_answers_with_the_warm_start_searched() -> None:
    """A hurried dispatcher run: with the stop already true, the warm start after its
    local search is the answer, and no greedy solution is built to compete with it (so
    `switch_gain` has nothing to choose between). Without a warm start the greedy one is
    still the answer."""
    differs = 0
    for seed in range(12):
        inst = random_instance(seed, n_tasks=12, m=3, mw=0.2, open_routes=True, tight=60.0)
        tasks = [int(t) for t in inst.tasks]
        warm = [tasks[0::3], tasks[1::3], tasks[2::3]]
        runs = [solve(inst, MaxIterations(0), 1, params=AcoConfig(switch_gain=g),
                      warm_start=warm).best for g in (0.0, 1.0)]
        assert runs[0].routes == runs[1].routes and runs[0].feasible
        cold = solve(inst, MaxIterations(0), 1).best
        differs += cold.routes != runs[0].routes
        assert cold.feasible
    assert differs  # the greedy solution would have been another one


def test_a_stop_flag_set_stops_the_local_search_too() -> None:
    """Hurried with a `StopFlag` already set, a run answers what the quick path would:
    its warm start as given (each route cut where it stops being feasible) and the rest
    placed by cheapest insertion. The compiled local search sees the flag and makes no
    move. A stop the kernels cannot see (`StopWhen`) lets that search run: its answer is
    the warm start improved. A flag never set changes nothing."""
    searched = 0
    for seed in range(12):
        inst = random_instance(seed, n_tasks=12, m=3, mw=0.2, open_routes=True, tight=60.0)
        tasks = [int(t) for t in inst.tasks]
        warm = [tasks[0::3], tasks[1::3], tasks[2::3]]
        flag = StopFlag()
        flag.set()
        stopped = solve(inst, FirstOf(MaxIterations(50), flag), 1, warm_start=warm).best
        assert stopped.feasible
        quick = solve(inst, MaxIterations(1), 1, warm_start=warm, insert_only=True).best
        assert stopped.routes == quick.routes
        after_search = solve(inst, FirstOf(MaxIterations(50), StopWhen(lambda: True)), 1,
                             warm_start=warm).best
        searched += after_search.routes != stopped.routes
        quiet = solve(inst, FirstOf(MaxIterations(20), StopFlag()), 3, warm_start=warm).best
        assert quiet == solve(inst, MaxIterations(20), 3, warm_start=warm).best
    assert searched  # the local search would have moved tasks


def test_a_run_hurried_before_its_first_solution_still_places_every_task() -> None:
    """A fleet with no plans yet has an empty warm start: a run hurried at once (the
    dispatcher's worker on a loaded machine, hurried before its first search) used to
    come back with nothing planned. Now it answers the cheapest insertions."""
    for seed in range(6):
        inst = random_instance(seed, n_tasks=12, m=3, mw=0.2, open_routes=True, tight=60.0)
        flag = StopFlag()
        flag.set()
        empty: list[list[int]] = [[], [], []]
        hurried = solve(inst, FirstOf(MaxIterations(50), flag), 1, warm_start=empty).best
        quick = solve(inst, MaxIterations(1), 1, warm_start=empty, insert_only=True).best
        assert hurried.routes == quick.routes
        assert sum(len(r) for r in hurried.routes) > 0
