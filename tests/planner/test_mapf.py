"""MAPF: PBS and prioritised planning on small graphs, checked by an independent checker."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

from planner.mapf import (
    Budget,
    DistanceCache,
    MapfAgent,
    MapfProblem,
    MapfResult,
    from_networkx,
    grid_graph,
    pbs,
    plan_path,
    prioritised,
    read_grid,
    read_scen,
    reserve,
    scen_problem,
)

MAPF_DIR = Path(__file__).resolve().parents[2].parent / "shared" / "benchmarks" / "mapf"

# 0-1-2-3-4 with a pocket 5 next to node 1.
CORRIDOR = ((1,), (0, 2, 5), (1, 3), (2, 4), (3,), (1,))


def conflicts_of(problem: MapfProblem, paths: dict[str, tuple[int, ...]],
                 until: int | None = None) -> list[str]:
    """Every vertex, footprint and swap conflict up to `until` (default: when all have arrived)."""
    conf = problem.conflicts

    def near(u: int, v: int) -> bool:
        return u == v or (conf is not None and v in conf[u])

    def at(p: tuple[int, ...], t: int) -> int:
        return p[min(t, len(p) - 1)]

    ids = sorted(paths)
    end = max(len(p) for p in paths.values()) if until is None else until
    found = []
    for t in range(end + 1):
        for i, a in enumerate(ids):
            for b in ids[i + 1:]:
                pa, pb = paths[a], paths[b]
                if near(at(pa, t), at(pb, t)):
                    found.append(f"{a}/{b} at t={t} on {at(pa, t)}/{at(pb, t)}")
                if t > 0 and at(pa, t) == at(pb, t - 1) and at(pa, t - 1) == at(pb, t) \
                        and at(pa, t) != at(pa, t - 1):
                    found.append(f"{a}/{b} swap into t={t}")
    return found


def check_valid(problem: MapfProblem, result: MapfResult) -> None:
    """Paths start and end right, move only along edges, stay in the horizon, no conflicts."""
    assert result.solved and result.paths is not None, result.reason
    for a in problem.agents:
        p = result.paths[a.agent_id]
        assert p[0] == a.start and p[-1] == a.goal
        assert len(p) - 1 <= problem.max_steps
        for u, v in zip(p, p[1:], strict=False):
            assert u == v or v in problem.graph[u], f"{a.agent_id}: {u} -> {v} is not an edge"
    assert conflicts_of(problem, result.paths, problem.window) == []


def ascii_graph(rows: Sequence[str]) -> tuple[tuple[tuple[int, ...], ...], np.ndarray]:
    free = np.array([[ch != "#" for ch in row] for row in rows])
    g = grid_graph(free)
    return g.adjacency, g.ids


def test_corridor_swap_pbs_solves_where_fixed_order_fails() -> None:
    """Head-on in a one-lane corridor: PBS finds that A must use the pocket; A-first fails."""
    problem = MapfProblem(CORRIDOR, (MapfAgent("A", 0, 4), MapfAgent("B", 4, 0)))
    result = pbs(problem)
    check_valid(problem, result)
    assert result.paths is not None and 5 in result.paths["A"]
    assert not prioritised(problem, order=["A", "B"]).solved
    good = prioritised(problem, order=["B", "A"])
    assert good.solved and good.sum_of_costs == result.sum_of_costs


def test_four_way_intersection() -> None:
    """Four agents cross a two-lane junction to the opposite arms."""
    adj, ids = ascii_graph(["##..##", "##..##", "......", "......", "##..##", "##..##"])
    n, s, w, e = int(ids[0, 2]), int(ids[5, 3]), int(ids[3, 0]), int(ids[2, 5])
    agents = (MapfAgent("N", n, s), MapfAgent("S", s, n), MapfAgent("W", w, e),
              MapfAgent("E", e, w))
    problem = MapfProblem(adj, agents, max_steps=40)
    result = pbs(problem)
    check_valid(problem, result)


def test_one_cell_junction_shows_pbs_incomplete() -> None:
    """On a one-cell junction a solution exists (each pair dodges into a third arm), but
    in every ordering the higher of N/S drives straight through: PBS reports exhaustion."""
    adj, ids = ascii_graph(["##.##", "##.##", ".....", "##.##", "##.##"])
    n, s, w, e = int(ids[0, 2]), int(ids[4, 2]), int(ids[2, 0]), int(ids[2, 4])
    agents = (MapfAgent("N", n, s), MapfAgent("S", s, n), MapfAgent("W", w, e),
              MapfAgent("E", e, w))
    result = pbs(MapfProblem(adj, agents, max_steps=40))
    assert not result.solved and "exhausted" in result.reason


def test_parked_agent_steps_aside() -> None:
    """A robot parked on the only route (goal = start) leaves for the pocket and comes back."""
    problem = MapfProblem(CORRIDOR, (MapfAgent("go", 0, 4), MapfAgent("park", 1, 1)))
    result = pbs(problem)
    check_valid(problem, result)
    assert result.paths is not None
    assert result.paths["park"][0] == result.paths["park"][-1] == 1
    assert len(result.paths["park"]) > 1
    assert not prioritised(problem, order=["park", "go"]).solved


def test_footprint_conflicts_honoured() -> None:
    """With neighbours in each other's footprint, no two robots are ever adjacent."""
    adj, ids = ascii_graph(["......", "......", "......"])
    conflicts = tuple(tuple(nbrs) for nbrs in adj)
    agents = (MapfAgent("a", int(ids[1, 0]), int(ids[1, 5])),
              MapfAgent("b", int(ids[1, 5]), int(ids[1, 0])))
    loose = pbs(MapfProblem(adj, agents, max_steps=30))
    tight_problem = MapfProblem(adj, agents, conflicts, max_steps=30)
    tight = pbs(tight_problem)
    check_valid(tight_problem, tight)
    assert loose.sum_of_costs is not None and tight.sum_of_costs is not None
    assert tight.sum_of_costs > loose.sum_of_costs  # the footprint costs a detour


def test_window_ignores_later_conflicts() -> None:
    """A head-on swap with no pocket is solved within a 1-step window and collides after."""
    line = ((1,), (0, 2), (1, 3), (2, 4), (3, 5), (4,))
    agents = (MapfAgent("A", 0, 5), MapfAgent("B", 5, 0))
    assert not pbs(MapfProblem(line, agents)).solved
    windowed = MapfProblem(line, agents, window=1)
    result = pbs(windowed)
    check_valid(windowed, result)
    assert result.paths is not None and conflicts_of(windowed, result.paths) != []


def test_goal_held_only_after_others_pass() -> None:
    """An agent whose goal a higher agent crosses later arrives after that crossing."""
    reserved = reserve(MapfProblem(CORRIDOR, (MapfAgent("x", 0, 4),)), [(0, 1, 2, 3, 4)])
    problem = MapfProblem(CORRIDOR, (MapfAgent("y", 5, 2),))
    r = plan_path(problem, 5, 2, reserved, DistanceCache(CORRIDOR))
    assert r.path is not None and r.path[-1] == 2 and len(r.path) - 1 > 2


def test_deterministic() -> None:
    """Same input, same paths and counters."""
    adj, ids = ascii_graph([".....", ".#.#.", ".....", ".#.#.", "....."])
    nodes = sorted(int(v) for v in ids.ravel() if v >= 0)
    agents = tuple(MapfAgent(f"r{k}", nodes[k], nodes[-1 - k]) for k in range(5))
    problem = MapfProblem(adj, agents, max_steps=60)
    first, second = pbs(problem), pbs(problem)
    check_valid(problem, first)
    assert (first.paths, first.expansions, first.nodes) == (
        second.paths, second.expansions, second.nodes)


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"agents": (MapfAgent("a", 0, 9),)}, "agents[0].goal"),
    ({"agents": (MapfAgent("a", 0, 4), MapfAgent("a", 2, 3))}, "agents[1].agent_id"),
    ({"agents": (MapfAgent("a", 0, 4), MapfAgent("b", 0, 3))}, "agents[1].start"),
    ({"agents": (MapfAgent("a", 0, 4), MapfAgent("b", 2, 4))}, "agents[1].goal"),
    ({"window": -1}, "window"),
    ({"max_steps": 0}, "max_steps"),
    ({"graph": ((1,), (7,))}, "graph[1]"),
    ({"conflicts": ((1,), (), (), (), (), ())}, "conflicts"),
])
def test_bad_input_names_the_field(kwargs: dict[str, object], field: str) -> None:
    """A malformed problem is a ValueError naming the offending field."""
    args: dict[str, object] = {"graph": CORRIDOR, "agents": (MapfAgent("a", 0, 4),)}
    args.update(kwargs)
    with pytest.raises(ValueError, match=field.replace("[", r"\[").replace("]", r"\]")):
        MapfProblem(**args)  # type: ignore[arg-type]


def test_budget_stops_with_a_reason() -> None:
    """A spent budget ends the search unsolved with a reason; so does an exhausted one."""
    problem = MapfProblem(CORRIDOR, (MapfAgent("A", 0, 4), MapfAgent("B", 4, 0)))
    stopped = pbs(problem, Budget(max_nodes=0))
    assert not stopped.solved and stopped.paths is None and "stopped" in stopped.reason
    timed = pbs(problem, lambda nodes, elapsed: elapsed > 0.0 and nodes > 0)
    assert not timed.solved and "stopped" in timed.reason
    line = ((1,), (0, 2), (1,))
    stuck = pbs(MapfProblem(line, (MapfAgent("A", 0, 2), MapfAgent("B", 2, 0))))
    assert not stuck.solved and "exhausted" in stuck.reason and stuck.seconds < 1.0


def test_expansion_limit_is_reported() -> None:
    """The low-level search gives up at its expansion bound and says so."""
    problem = MapfProblem(CORRIDOR, (MapfAgent("A", 0, 4),))
    result = prioritised(problem, max_expansions=1)
    assert not result.solved and "expansion limit" in result.reason


def test_from_networkx_maps_labels() -> None:
    """Labels become ids in node order; footprint relations are mapped too."""
    g = nx.path_graph(["p", "q", "r", "s"])
    g.add_edge("q", "t")
    problem, labels = from_networkx(g, [("A", "p", "s"), ("B", "s", "p")],
                                    conflicts={"r": ["t"], "t": ["r"]})
    assert problem.conflicts is not None
    assert problem.conflicts[labels.index("t")] == (labels.index("r"), labels.index("t"))
    plain = MapfProblem(problem.graph, problem.agents)  # with the footprint, t is no refuge
    result = pbs(plain)
    check_valid(plain, result)
    assert result.paths is not None and labels[result.paths["A"][0]] == "p"
    assert "t" in {labels[v] for p in result.paths.values() for v in p}


@pytest.mark.skipif(not MAPF_DIR.exists(), reason="../shared/benchmarks/mapf is not present")
def test_movingai_warehouse_instance() -> None:
    """Ten agents of a MovingAI warehouse scenario: PBS returns conflict-free paths."""
    grid = read_grid(MAPF_DIR / "maps" / "warehouse-10-20-10-2-1.map")
    rows = read_scen(MAPF_DIR / "scen-random" / "warehouse-10-20-10-2-1-random-1.scen")
    assert len(grid.adjacency) == 5699 and len(rows) == 1000
    problem = scen_problem(grid, rows, 10, max_steps=400)
    assert grid.cells[problem.agents[0].start] == rows[0].start
    result = pbs(problem, Budget(seconds=5.0))
    check_valid(problem, result)
    cache = DistanceCache(problem.graph)
    assert result.sum_of_costs is not None
    assert result.sum_of_costs >= sum(cache.to(a.goal)[a.start] for a in problem.agents)


def test_joint_astar_solves_a_bay_swap_no_priority_order_can() -> None:
    """A line 0-1-2-3-4 with a bay 5 off node 2; a goes 1 -> 4, b goes 3 -> 0. Whichever
    agent PBS puts on top drives straight on, and the other cannot reach the bay in
    time; the joint search lets one wait while the other steps into the bay."""
    from planner.mapf import first_conflict
    from planner.mapf.joint_astar import joint_astar

    g = nx.Graph([(0, 1), (1, 2), (2, 3), (3, 4), (2, 5)])
    problem, _ = from_networkx(g, [("a", 1, 4), ("b", 3, 0)])
    assert not pbs(problem).solved
    res = joint_astar(problem)
    assert res.solved and res.paths is not None
    a, b = res.paths["a"], res.paths["b"]
    assert (a[0], a[-1], b[0], b[-1]) == (1, 4, 3, 0) and (5 in a) != (5 in b)
    assert first_conflict(problem, [a, b]) is None
