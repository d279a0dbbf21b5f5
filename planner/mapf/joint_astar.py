"""Joint-state A* for a few agents: complete and makespan-optimal, bounded (pure).

A state is every agent's node at once; a step moves any subset of the agents
along an edge (the others wait), so waiting for another agent is as natural as
moving. Steps that put two agents on conflicting nodes (footprints, as in
`planner.mapf.problem`) or swap two agents along an edge are not allowed. The
heuristic is the largest remaining graph distance, exact when the agents do not
interact, so the search expands little more than the interaction costs.

Priority searches (PBS, prioritised planning) are incomplete where the agent that
passes must first wait for the other to step aside: the top agent of an ordering
never waits. Conflict-based search finds such solutions but, in a corridor, only
after branching over every way of waiting (1,274 nodes for two robots beside a
one-robot bay). The joint state space of two or three agents on a local graph is
small enough to search outright: (degree + 1)^k successors per state.
"""

from __future__ import annotations

import heapq
import itertools
import time

from planner.mapf.pbs import MapfResult
from planner.mapf.problem import MapfProblem
from planner.mapf.space_time import DistanceCache

State = tuple[int, ...]
DEFAULT_MAX_EXPANSIONS = 20_000


def joint_astar(problem: MapfProblem, max_expansions: int = DEFAULT_MAX_EXPANSIONS,
                seconds: float | None = None) -> MapfResult:
    """Shortest-makespan joint paths for `problem`'s agents (all of them, at once)."""
    started = time.perf_counter()
    cache = DistanceCache(problem.graph)
    dists = [cache.to(a.goal) for a in problem.agents]
    start = tuple(a.start for a in problem.agents)
    goal = tuple(a.goal for a in problem.agents)

    def h(s: State) -> int:
        return max(d[v] for d, v in zip(dists, s, strict=True))

    def result(paths: dict[str, tuple[int, ...]] | None, reason: str, n: int) -> MapfResult:
        return MapfResult(paths, paths is not None, n, time.perf_counter() - started, reason,
                          1)

    if any(d[v] < 0 for d, v in zip(dists, start, strict=True)):
        return result(None, "a goal is unreachable", 0)
    parent: dict[State, State | None] = {start: None}
    depth = {start: 0}
    heap = [(h(start), 0, start)]
    expansions = 0
    while heap:
        _, g, s = heapq.heappop(heap)
        if g > depth[s]:
            continue
        if s == goal:
            return result(_paths(problem, parent, s), "solved", expansions)
        expansions += 1
        if expansions > max_expansions or (
                seconds is not None and time.perf_counter() - started > seconds):
            return result(None, f"stopped after {expansions} joint states", expansions)
        if g + 1 > problem.max_steps:
            continue
        for nxt in _successors(problem, s, dists):
            if depth.get(nxt, 1 << 30) > g + 1:
                depth[nxt] = g + 1
                parent[nxt] = s
                heapq.heappush(heap, (g + 1 + h(nxt), g + 1, nxt))
    return result(None, "no joint solution within the horizon", expansions)


def _successors(problem: MapfProblem, s: State, dists: list[list[int]]) -> list[State]:
    options = [(v, *(u for u in problem.graph[v] if d[u] >= 0)) for v, d in zip(s, dists,
                                                                                   strict=True)]
    out = []
    for nxt in itertools.product(*options):
        if nxt != s and _valid(problem, s, nxt):
            out.append(nxt)
    return out


def _valid(problem: MapfProblem, s: State, nxt: State) -> bool:
    for i in range(len(nxt)):
        near = problem.conflict_set(nxt[i])
        for j in range(i + 1, len(nxt)):
            if nxt[j] in near:
                return False
            if nxt[i] == s[j] and nxt[j] == s[i]:
                return False  # a swap along one edge
    return True


def _paths(problem: MapfProblem, parent: dict[State, State | None], s: State
           ) -> dict[str, tuple[int, ...]]:
    states = []
    cur: State | None = s
    while cur is not None:
        states.append(cur)
        cur = parent[cur]
    states.reverse()
    return {a.agent_id: _trim(tuple(st[i] for st in states))
            for i, a in enumerate(problem.agents)}


def _trim(path: tuple[int, ...]) -> tuple[int, ...]:
    """Drop the waits at the goal after the agent's last arrival there."""
    end = len(path)
    while end > 1 and path[end - 2] == path[-1]:
        end -= 1
    return path[:end]


__all__ = ["joint_astar"]
