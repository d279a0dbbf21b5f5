"""Lifelong MAPF: rolling-horizon runs on small grids, checked step by step for collisions."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from planner.mapf import Budget, GridGraph, MapfProblem, MapfResult, grid_graph, read_grid
from planner.mapf.lifelong import (
    LifelongParams,
    LifelongResult,
    Solver,
    shelf_side_cells,
    simulate,
    solve_pbs,
    solve_prioritised,
    step_collisions,
)

MAPF_DIR = Path(__file__).resolve().parents[2].parent / "shared" / "benchmarks" / "mapf"
SOLVERS = {"pbs": solve_pbs, "pp": solve_prioritised}
STOP = Budget(max_nodes=2000)  # node-bounded, so runs are deterministic


def ascii_grid(rows: Sequence[str]) -> GridGraph:
    return grid_graph(np.array([[ch != "#" for ch in row] for row in rows]))


# A one-lane corridor with a pocket above its fourth cell.
CORRIDOR = ascii_grid(["###.####", "........"])
ROOM = ascii_grid(["......", "......", "......", "......", "......"])


def run(grid: GridGraph, solver: Solver, agents: int, seed: int = 0,
        steps: int = 300, **kw: object) -> LifelongResult:
    params = LifelongParams(agents, steps, max_steps=64, **kw)  # type: ignore[arg-type]
    return simulate(grid.adjacency, range(len(grid.adjacency)), solver, params,
                    np.random.default_rng(seed), STOP)


def outcome(r: LifelongResult) -> tuple[object, ...]:
    """Everything but wall-clock timings."""
    return (r.steps, r.goals_reached, r.rounds, r.failed_rounds, r.longest_wait,
            r.collisions, r.invalid_moves, r.finished, r.failures)


@pytest.mark.parametrize("solver", sorted(SOLVERS))
@pytest.mark.parametrize("agents", [2, 4, 6])
def test_room_runs_without_collisions(solver: str, agents: int) -> None:
    """An open 6 x 5 room: every executed step is collision-free and goals get done."""
    r = run(ROOM, SOLVERS[solver], agents, seed=agents)
    assert r.collisions == 0 and r.invalid_moves == 0
    assert r.finished and r.steps == 300 and r.rounds == 60
    assert r.throughput > 0
    assert len(r.plan_seconds) == r.rounds and r.max_plan_seconds >= r.mean_plan_seconds


def test_pbs_keeps_the_room_flowing() -> None:
    """With six agents in the room, PBS fails no round over 300 steps."""
    r = run(ROOM, solve_pbs, 6, seed=3)
    assert r.failed_rounds == 0 and r.failures == ()
    assert r.throughput > 50


@pytest.mark.parametrize("solver", sorted(SOLVERS))
@pytest.mark.parametrize("agents", [2, 3])
def test_corridor_never_collides(solver: str, agents: int) -> None:
    """In the corridor the run survives failed rounds (PBS is incomplete: an agent parked on
    its goal in the window can wall another in), with reasons recorded, and never collides."""
    r = run(CORRIDOR, SOLVERS[solver], agents, seed=3)
    assert r.collisions == 0 and r.invalid_moves == 0 and r.finished
    assert r.goals_reached > 0
    assert len(r.failures) == r.failed_rounds
    assert all(f.startswith("t=") for f in r.failures)


def test_pbs_corridor_deadlock_is_reported() -> None:
    """Seed 3 reaches a state no priority order solves: failed rounds and a long wait."""
    r = run(CORRIDOR, solve_pbs, 2, seed=3)
    assert r.failed_rounds > 0 and "exhausted" in r.failures[0]
    assert r.longest_wait >= 5 * 10


@pytest.mark.parametrize("solver", sorted(SOLVERS))
def test_same_seed_same_run(solver: str) -> None:
    """Same seed, same run; another seed, another task stream."""
    first = run(ROOM, SOLVERS[solver], 5, seed=11)
    assert outcome(first) == outcome(run(ROOM, SOLVERS[solver], 5, seed=11))
    assert outcome(first) != outcome(run(ROOM, SOLVERS[solver], 5, seed=12))


def test_failed_solver_means_waiting() -> None:
    """A solver that always fails: every round fails and nobody moves, safely."""

    def never(problem: MapfProblem, stop: object, cache: object) -> MapfResult:
        return MapfResult(None, False, 0, 0.0, "no luck")

    r = run(ROOM, never, 4, steps=23)
    assert r.rounds == r.failed_rounds == 5 and r.goals_reached == 0
    assert r.longest_wait == 23 and r.collisions == 0 and r.finished
    assert r.failures[1] == "t=5: no luck"


def test_colliding_solver_is_caught() -> None:
    """The independent check counts what a bad solver does, instead of trusting it."""

    def pile_up(problem: MapfProblem, stop: object, cache: object) -> MapfResult:
        target = problem.agents[0].start
        paths: dict[str, tuple[int, ...]] = {a.agent_id: (a.start, target)
                                             for a in problem.agents}
        return MapfResult(paths, True, 0, 0.0, "solved")

    r = run(ROOM, pile_up, 3, steps=5)
    assert r.collisions > 0 and r.invalid_moves > 0


def test_run_budget_ends_unfinished() -> None:
    """A spent total planning budget ends the run early and says so."""
    r = run(ROOM, solve_pbs, 3, max_seconds=0.0)
    assert not r.finished and r.steps == 0 and r.throughput == 0.0


def test_step_collisions() -> None:
    """Vertex sharing and edge swaps are counted once per pair; following is allowed."""
    assert step_collisions([0, 1], [1, 0]) == 1
    assert step_collisions([0, 2], [1, 1]) == 1
    assert step_collisions([0, 1, 2], [1, 2, 3]) == 0
    assert step_collisions([0, 1, 5], [3, 3, 3]) == 3


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"agents": 0}, "agents"),
    ({"steps": 0}, "steps"),
    ({"replan_every": 0}, "replan_every"),
    ({"window": 4}, "window"),
    ({"max_steps": 10}, "max_steps"),
    ({"max_seconds": -1.0}, "max_seconds"),
    ({"agents": True}, "agents"),
])
def test_bad_params_name_the_field(kwargs: dict[str, object], field: str) -> None:
    """A bad parameter is a ValueError naming it (default h = 5, w = 10)."""
    args: dict[str, object] = {"agents": 3}
    args.update(kwargs)
    with pytest.raises(ValueError, match=f"LifelongParams.{field}"):
        LifelongParams(**args)  # type: ignore[arg-type]


@pytest.mark.parametrize(("tasks", "why"), [
    ([0, 1, 2, 3], "need at least"),
    ([0, 1, 2, 3, 4, 99], "not node ids"),
])
def test_bad_tasks_name_the_field(tasks: list[int], why: str) -> None:
    """Too few or foreign task locations are a ValueError naming `tasks`."""
    with pytest.raises(ValueError, match=f"tasks: .*{why}"):
        simulate(ROOM.adjacency, tasks, solve_pbs, LifelongParams(3),
                 np.random.default_rng(0), STOP)


def test_unreachable_tasks_rejected() -> None:
    """Task locations in two disconnected rooms are rejected before any planning."""
    split = ascii_grid(["...#...", "...#..."])
    with pytest.raises(ValueError, match="tasks: .*cannot be reached"):
        simulate(split.adjacency, range(len(split.adjacency)), solve_pbs,
                 LifelongParams(2), np.random.default_rng(0), STOP)


def test_shelf_side_cells() -> None:
    """Cells beside an inner obstacle count; cells beside only the outer border do not."""
    grid = ascii_grid(["#####", "#...#", "#.#.#", "#...#", "#####"])
    sides = {grid.cells[v] for v in shelf_side_cells(grid)}
    assert sides == {(2, 1), (1, 2), (3, 2), (2, 3)}


@pytest.mark.skipif(not MAPF_DIR.exists(), reason="../shared/benchmarks/mapf is not present")
@pytest.mark.parametrize("solver", sorted(SOLVERS))
def test_warehouse_short_run(solver: str) -> None:
    """Ten agents for 50 steps on warehouse-10-20-10-2-1: collision-free, goals done."""
    grid = read_grid(MAPF_DIR / "maps" / "warehouse-10-20-10-2-1.map")
    r = simulate(grid.adjacency, shelf_side_cells(grid), SOLVERS[solver],
                 LifelongParams(10, 50), np.random.default_rng(7), STOP)
    assert r.collisions == 0 and r.invalid_moves == 0 and r.finished
    assert r.goals_reached > 0
