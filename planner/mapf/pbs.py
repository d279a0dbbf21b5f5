"""Priority-Based Search (PBS; Ma, Harabor, Stuckey, Li & Koenig, AAAI 2019) and plain
prioritised planning, on the windowed conflicts of `planner.mapf.problem`.

PBS searches depth-first over partial priority orderings. A node holds a
priority DAG (pairs hi -> lo) and one path per agent, each planned against
all agents above it. At the first conflict between a and b it makes two
children, a above b and b above a; each child replans the new lower agent
and then, in topological order, every agent below it whose path now
conflicts with an agent above it (the paper's UpdatePlan). A child whose
replanning fails is pruned; of the two, the cheaper is searched first.

PBS is not complete (a priority ordering may not exist where a solution
does), but it explores orderings instead of committing to one, so it solves
cases where any single fixed order fails. It is also not optimal. The
low-level tie-breaking on conflicts with unordered agents from the paper is
left out: ties go to the deeper state, then to insertion order.

Stopping is the caller's: a `Stop` is called with (high-level nodes, elapsed
seconds) before each node and each low-level search.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

from planner.mapf.problem import MapfError, MapfProblem
from planner.mapf.space_time import (
    DEFAULT_MAX_EXPANSIONS,
    DistanceCache,
    Path,
    plan_path,
    reserve,
)


class Stop(Protocol):
    def __call__(self, nodes: int, elapsed: float) -> bool: ...


@dataclass(frozen=True)
class Budget:
    """Stop after `max_nodes` high-level nodes or `seconds` of wall time (None: no limit)."""

    max_nodes: int | None = 10_000
    seconds: float | None = None

    def __post_init__(self) -> None:
        if self.max_nodes is not None and self.max_nodes < 0:
            raise MapfError(f"Budget.max_nodes: must be >= 0 (got {self.max_nodes})")
        if self.seconds is not None and not self.seconds >= 0:
            raise MapfError(f"Budget.seconds: must be >= 0 (got {self.seconds})")

    def __call__(self, nodes: int, elapsed: float) -> bool:
        return ((self.max_nodes is not None and nodes >= self.max_nodes)
                or (self.seconds is not None and elapsed >= self.seconds))


@dataclass(frozen=True)
class MapfResult:
    """Paths by agent id (None unless solved), low-level expansions, wall time, and why.

    `nodes` counts high-level (priority) nodes: 1 for prioritised planning.
    """

    paths: dict[str, tuple[int, ...]] | None
    solved: bool
    expansions: int
    seconds: float
    reason: str
    nodes: int = 0

    @property
    def sum_of_costs(self) -> int | None:
        """Sum of arrival times at the goals (None unless solved)."""
        return None if self.paths is None else sum(len(p) - 1 for p in self.paths.values())


@dataclass(frozen=True)
class Conflict:
    a: int  # agent indices, a < b
    b: int
    t: int
    kind: str  # "vertex" (including footprint) or "swap"


def _at(p: Path, t: int) -> int:
    return p[t] if t < len(p) else p[-1]


def first_conflict(problem: MapfProblem, paths: Sequence[Path]) -> Conflict | None:
    """The earliest conflict among `paths` (agent order breaks ties), or None.

    A swap between t - 1 and t is reported before a vertex conflict at t.
    """
    end = min(problem.limit, max((len(p) - 1 for p in paths), default=0))
    for t in range(end + 1):
        here: dict[int, int] = {}
        moves: dict[tuple[int, int], int] = {}
        vertex: Conflict | None = None
        for i, p in enumerate(paths):
            v = _at(p, t)
            if vertex is None:
                for u in problem.conflict_set(v):
                    j = here.get(u)
                    if j is not None:
                        vertex = Conflict(j, i, t, "vertex")
                        break
            here[v] = i
            u = _at(p, t - 1) if t > 0 else v
            if u != v:
                j = moves.get((v, u))
                if j is not None:
                    return Conflict(j, i, t - 1, "swap")
                moves[(u, v)] = i
        if vertex is not None:
            return vertex
    return None


def _pair_conflicts(problem: MapfProblem, p: Path, q: Path) -> bool:
    return first_conflict(problem, (p, q)) is not None


@dataclass(frozen=True)
class _Node:
    paths: tuple[Path, ...]
    above: frozenset[tuple[int, int]]  # (hi, lo): hi has priority over lo
    cost: int


class _Stopped(Exception):
    """The caller's stop fired inside a node's replanning."""


class _Search:
    """One solve's state: the problem, the cache, counters and the stopping rule."""

    def __init__(self, problem: MapfProblem, stop: Stop, cache: DistanceCache,
                 max_expansions: int) -> None:
        self.problem = problem
        self.stop = stop
        self.cache = cache
        self.max_expansions = max_expansions
        self.t0 = time.perf_counter()
        self.nodes = 0
        self.expansions = 0
        self.failure = ""

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def plan(self, i: int, higher: Sequence[Path]) -> Path | None:
        if self.stop(self.nodes, self.elapsed()):
            raise _Stopped
        a = self.problem.agents[i]
        r = plan_path(self.problem, a.start, a.goal, reserve(self.problem, higher), self.cache,
                      self.max_expansions)
        self.expansions += r.expansions
        if r.path is None:
            self.failure = f"agent {a.agent_id!r}: {r.reason}"
        return r.path

    def result(self, paths: Sequence[Path] | None, reason: str) -> MapfResult:
        named = None if paths is None else {
            a.agent_id: p for a, p in zip(self.problem.agents, paths, strict=True)}
        return MapfResult(named, paths is not None, self.expansions, self.elapsed(), reason,
                          self.nodes)


def _closure(start: int, edges: Mapping[int, set[int]]) -> set[int]:
    seen: set[int] = set()
    todo = [start]
    while todo:
        for u in edges.get(todo.pop(), ()):
            if u not in seen:
                seen.add(u)
                todo.append(u)
    return seen


def _update(s: _Search, node: _Node, hi: int, lo: int) -> _Node | None:
    """UpdatePlan: add hi above lo, replan lo and the agents below it that now conflict."""
    above = node.above | {(hi, lo)}
    down: dict[int, set[int]] = {}
    up: dict[int, set[int]] = {}
    for h, lw in above:
        down.setdefault(h, set()).add(lw)
        up.setdefault(lw, set()).add(h)
    affected = _closure(lo, down) | {lo}
    paths = list(node.paths)
    for x in _topological(affected, up):
        higher = sorted(_closure(x, up))
        if x != lo and not any(_pair_conflicts(s.problem, paths[x], paths[y]) for y in higher):
            continue
        p = s.plan(x, [paths[y] for y in higher])
        if p is None:
            return None
        paths[x] = p
    return _Node(tuple(paths), frozenset(above), sum(len(p) - 1 for p in paths))


def _topological(nodes: set[int], up: Mapping[int, set[int]]) -> list[int]:
    """`nodes` with every agent after those above it (ties by index, for determinism)."""
    indeg = {x: len(up.get(x, set()) & nodes) for x in nodes}
    ready = sorted(x for x, d in indeg.items() if d == 0)
    out: list[int] = []
    while ready:
        x = ready.pop(0)
        out.append(x)
        for y in sorted(nodes):
            if x in up.get(y, ()):
                indeg[y] -= 1
                if indeg[y] == 0:
                    ready.append(y)
        ready.sort()
    return out


def pbs(problem: MapfProblem, stop: Stop | None = None, cache: DistanceCache | None = None,
        max_expansions: int = DEFAULT_MAX_EXPANSIONS) -> MapfResult:
    """Solve `problem` with PBS; `stop` defaults to `Budget()` (10,000 nodes)."""
    cache = cache or DistanceCache(problem.graph)
    cache.check(problem)
    s = _Search(problem, stop or Budget(), cache, max_expansions)
    try:
        root_paths = []
        for i in range(len(problem.agents)):
            p = s.plan(i, ())
            if p is None:
                return s.result(None, f"no path even alone: {s.failure}")
            root_paths.append(p)
        stack = [_Node(tuple(root_paths), frozenset(), sum(len(p) - 1 for p in root_paths))]
        while stack:
            if s.stop(s.nodes, s.elapsed()):
                raise _Stopped
            node = stack.pop()
            s.nodes += 1
            c = first_conflict(problem, node.paths)
            if c is None:
                return s.result(node.paths, "solved")
            children = []
            for hi, lo in ((c.a, c.b), (c.b, c.a)):
                if (lo, hi) in node.above:
                    continue
                child = _update(s, node, hi, lo)
                if child is not None:
                    children.append(child)
            # Depth-first, cheaper child on top of the stack.
            children.sort(key=lambda n: n.cost, reverse=True)
            stack.extend(children)
    except _Stopped:
        return s.result(None, f"stopped by the caller after {s.nodes} nodes, "
                              f"{s.elapsed():.2f} s")
    return s.result(None, "priority search exhausted: no ordering found"
                          + (f" (last failure: {s.failure})" if s.failure else ""))


def prioritised(problem: MapfProblem, order: Sequence[str] | None = None,
                stop: Stop | None = None, cache: DistanceCache | None = None,
                max_expansions: int = DEFAULT_MAX_EXPANSIONS) -> MapfResult:
    """Plain prioritised planning (Erdmann & Lozano-Perez 1987; Silver 2005): agents in
    `order` (default: as listed), each against all earlier ones; fails at the first
    agent with no path."""
    cache = cache or DistanceCache(problem.graph)
    cache.check(problem)
    ids = [a.agent_id for a in problem.agents]
    if order is None:
        order = ids
    elif sorted(order) != sorted(ids):
        raise MapfError(f"order: must list each agent id once (got {list(order)})")
    index = {aid: i for i, aid in enumerate(ids)}
    s = _Search(problem, stop or Budget(), cache, max_expansions)
    s.nodes = 1
    paths: list[Path | None] = [None] * len(ids)
    planned: list[Path] = []
    try:
        for rank, aid in enumerate(order):
            p = s.plan(index[aid], planned)
            if p is None:
                return s.result(None, f"rank {rank}: {s.failure} against the {rank} before it")
            paths[index[aid]] = p
            planned.append(p)
    except _Stopped:
        return s.result(None, f"stopped by the caller after {len(planned)} agents, "
                              f"{s.elapsed():.2f} s")
    return s.result([p for p in paths if p is not None], "solved")


__all__ = ["Budget", "Conflict", "MapfResult", "Stop", "first_conflict", "pbs",
           "prioritised"]
