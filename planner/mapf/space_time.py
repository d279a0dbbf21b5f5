"""Single-agent space-time A* against the reservations of higher-priority agents.

States are (node, t); a step moves along an edge or waits, at unit cost, so a
path's cost is its arrival time T at the goal. The heuristic is the exact
graph distance to the goal (a reverse BFS table, kept in a `DistanceCache`
that the caller owns and may share between solves on the same graph).

Reservations follow the problem's conflict rules (see `planner.mapf.problem`):
a higher agent at u at time t blocks every node of `conflicts[u]` at t, its
move u -> v between t and t + 1 blocks the swap v -> u, and once it has
arrived it blocks its goal's conflict set until the horizon. Only t <= the
problem's `limit` (window) is reserved. A path is accepted only if the agent
can stay on its goal from its arrival to the limit, so a higher agent passing
over the goal later makes that arrival time unusable (it must come later).

Two observations keep the search finite and small: after the last reserved
time only parked agents block, so (v, t) for later t are one state; and past
the window nothing is reserved, so the rest of the path is a shortest path.
"""

from __future__ import annotations

import heapq
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

from planner.mapf.problem import MapfError, MapfProblem

Path = tuple[int, ...]
DEFAULT_MAX_EXPANSIONS = 200_000
_INF = 1 << 60


class DistanceCache:
    """Reverse-BFS distance tables to each goal on one graph (filled on demand)."""

    def __init__(self, graph: tuple[tuple[int, ...], ...]) -> None:
        self.graph = graph
        reverse: list[list[int]] = [[] for _ in graph]
        for v, nbrs in enumerate(graph):
            for u in nbrs:
                reverse[u].append(v)
        self._reverse = tuple(tuple(r) for r in reverse)
        self._tables: dict[int, list[int]] = {}

    def to(self, goal: int) -> list[int]:
        """Steps from every node to `goal` (-1: cannot reach it). Do not modify the list."""
        table = self._tables.get(goal)
        if table is None:
            table = [-1] * len(self.graph)
            table[goal] = 0
            queue = deque([goal])
            while queue:
                v = queue.popleft()
                for u in self._reverse[v]:
                    if table[u] < 0:
                        table[u] = table[v] + 1
                        queue.append(u)
            self._tables[goal] = table
        return table

    def check(self, problem: MapfProblem) -> None:
        if self.graph is not problem.graph and self.graph != problem.graph:
            raise MapfError("cache: DistanceCache was built for a different graph")


@dataclass(frozen=True)
class Reservations:
    """Space-time cells, swap moves and parked nodes held by higher-priority agents."""

    n: int
    limit: int
    cells: frozenset[int]  # t * n + v
    moves: frozenset[tuple[int, int, int]]  # (from, to, t): the forbidden move v -> u
    parked: dict[int, int]  # node -> first t from which it stays blocked to the limit
    last_cell: dict[int, int]  # node -> last t it is in `cells`
    static_from: int  # from this t on only `parked` blocks

    def blocked(self, v: int, t: int) -> bool:
        if t > self.limit:
            return False
        return t * self.n + v in self.cells or self.parked.get(v, _INF) <= t

    def holdable(self, v: int, t: int) -> bool:
        """Can an agent arriving at v at time t stay there through the limit?"""
        return t > self.limit or (t > self.last_cell.get(v, -1) and v not in self.parked)


def reserve(problem: MapfProblem, paths: Sequence[Path]) -> Reservations:
    """The reservations of `paths` (each ending at its goal, where the agent stays)."""
    n, limit = problem.node_count, problem.limit
    cells: set[int] = set()
    moves: set[tuple[int, int, int]] = set()
    parked: dict[int, int] = {}
    last_cell: dict[int, int] = {}
    latest = 0
    for p in paths:
        end = len(p) - 1
        for t in range(min(end, limit + 1)):
            for u in problem.conflict_set(p[t]):
                cells.add(t * n + u)
                last_cell[u] = max(last_cell.get(u, -1), t)
            if t < limit and p[t] != p[t + 1]:
                moves.add((p[t + 1], p[t], t))
        if end <= limit:
            for u in problem.conflict_set(p[end]):
                parked[u] = min(parked.get(u, _INF), end)
        latest = max(latest, min(end, limit + 1))
    return Reservations(n, limit, frozenset(cells), frozenset(moves), parked, last_cell,
                        latest)


@dataclass(frozen=True)
class SearchResult:
    """A path (None on failure), the A* expansions spent, and why it failed ('' if not)."""

    path: Path | None
    expansions: int
    reason: str = ""


def plan_path(problem: MapfProblem, start: int, goal: int, reserved: Reservations,
              cache: DistanceCache,
              max_expansions: int = DEFAULT_MAX_EXPANSIONS) -> SearchResult:
    """A cost-optimal path start -> goal avoiding `reserved`, within the horizon."""
    dist = cache.to(goal)
    horizon = problem.max_steps
    if dist[start] < 0:
        return SearchResult(None, 0, f"goal {goal} is unreachable from {start}")
    if dist[start] > horizon:
        return SearchResult(None, 0, f"goal {goal} is {dist[start]} steps away, "
                                     f"beyond the horizon {horizon}")
    if reserved.blocked(start, 0):
        return SearchResult(None, 0, f"start {start} is reserved at t=0")
    graph = problem.graph
    ts = reserved.static_from
    # The goal cannot be held before `ready`, so max(distance, ready - t) is still a
    # lower bound; without it A* fills all of space-time below a late crossing of the goal.
    if goal in reserved.parked:
        ready = reserved.limit + 1
        if ready > horizon:
            return SearchResult(None, 0, f"goal {goal} is taken by a parked agent")
    else:
        ready = reserved.last_cell.get(goal, -1) + 1
    h0 = max(dist[start], ready)
    # (f, h, tie, node, t): on equal f the deeper state first, then insertion order.
    heap: list[tuple[int, int, int, int, int]] = [(h0, h0, 0, start, 0)]
    parent: dict[tuple[int, int], tuple[int, int] | None] = {(start, 0): None}
    closed: set[tuple[int, int]] = set()
    tie = 0
    expansions = 0
    while heap:
        _, h, _, v, t = heapq.heappop(heap)
        key = (v, min(t, ts))
        if key in closed:
            continue
        closed.add(key)
        if t > reserved.limit or (v == goal and reserved.holdable(v, t)):
            return SearchResult(_finish(parent, (v, t), graph, dist), expansions)
        expansions += 1
        if expansions > max_expansions:
            return SearchResult(None, expansions, f"expansion limit {max_expansions} reached")
        nt = t + 1
        # Waiting changes nothing once only parked agents block.
        nbrs = graph[v] + (v,) if t < ts else graph[v]
        for w in nbrs:
            dw = dist[w]
            if dw < 0 or nt + dw > horizon or (w, min(nt, ts)) in closed:
                continue
            if reserved.blocked(w, nt) or (v, w, t) in reserved.moves:
                continue
            if (w, nt) not in parent:
                parent[(w, nt)] = (v, t)
                tie += 1
                hw = max(dw, ready - nt)
                heapq.heappush(heap, (nt + hw, hw, tie, w, nt))
    return SearchResult(None, expansions, "no path avoids the reservations within the horizon")


def _finish(parent: dict[tuple[int, int], tuple[int, int] | None], state: tuple[int, int],
            graph: tuple[tuple[int, ...], ...], dist: list[int]) -> Path:
    """The path to `state`, then (past the window) a shortest path on to the goal."""
    nodes: list[int] = []
    s: tuple[int, int] | None = state
    while s is not None:
        nodes.append(s[0])
        s = parent[s]
    nodes.reverse()
    v = nodes[-1]
    while dist[v] > 0:
        v = next(u for u in graph[v] if dist[u] == dist[v] - 1)
        nodes.append(v)
    return tuple(nodes)


__all__ = ["DEFAULT_MAX_EXPANSIONS", "DistanceCache", "Path", "Reservations", "SearchResult",
           "plan_path", "reserve"]
