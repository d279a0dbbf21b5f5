"""MAPF value objects: agents, and a problem on a graph with a footprint relation and a window.

Time is discrete: at each step an agent moves along one edge or waits. A path
lists an agent's node at t = 0, 1, ..., T and ends at its goal, where the agent
stays until the horizon `max_steps`. Two agents conflict at time t when one
stands on a node in the other's `conflicts` set (the node itself, and any node
closer than two robot radii), or when they swap ends of an edge between t and
t + 1. As in RHCR (Li et al., AAAI 2021), only conflicts at t <= `window`
count: beyond it the plan is a promise to be replanned, not a reservation.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from planner.errors import ProblemError

DEFAULT_MAX_STEPS = 256


class MapfError(ProblemError, ValueError):
    """A MAPF problem is malformed; the message names the field and the value."""


@dataclass(frozen=True)
class MapfAgent:
    """An agent going from node `start` to node `goal` (both node ids)."""

    agent_id: str
    start: int
    goal: int


@dataclass(frozen=True)
class MapfProblem:
    """Agents on a graph given as adjacency: `graph[v]` are the neighbours of node v.

    `conflicts[v]` are the nodes that may not be occupied while v is (None: only v
    itself). It is stored normalised: each set holds v, sorted, and the relation
    must be symmetric. `window` None means every step up to `max_steps` counts.
    """

    graph: tuple[tuple[int, ...], ...]
    agents: tuple[MapfAgent, ...]
    conflicts: tuple[tuple[int, ...], ...] | None = None
    window: int | None = None
    max_steps: int = DEFAULT_MAX_STEPS

    def __post_init__(self) -> None:
        graph = tuple(tuple(int(u) for u in nbrs) for nbrs in self.graph)
        n = len(graph)
        if n == 0:
            raise MapfError("graph: needs at least one node (got an empty adjacency)")
        for v, nbrs in enumerate(graph):
            for u in nbrs:
                if not 0 <= u < n:
                    raise MapfError(f"graph[{v}]: neighbour {u} is not a node id 0..{n - 1}")
                if u == v:
                    raise MapfError(f"graph[{v}]: self-loop {v} (waiting is implicit)")
            if len(set(nbrs)) != len(nbrs):
                raise MapfError(f"graph[{v}]: repeated neighbours {nbrs}")
        object.__setattr__(self, "graph", graph)
        object.__setattr__(self, "agents", tuple(self.agents))
        object.__setattr__(self, "conflicts", _normalise_conflicts(self.conflicts, n))
        self._check_agents(n)
        if self.window is not None and (isinstance(self.window, bool) or self.window < 0):
            raise MapfError(f"window: must be None or an int >= 0 (got {self.window!r})")
        if isinstance(self.max_steps, bool) or not self.max_steps >= 1:
            raise MapfError(f"max_steps: must be an int >= 1 (got {self.max_steps!r})")

    def _check_agents(self, n: int) -> None:
        seen: dict[str, int] = {}
        starts: dict[int, str] = {}
        goals: dict[int, str] = {}
        for k, a in enumerate(self.agents):
            if not isinstance(a, MapfAgent):
                raise MapfError(f"agents[{k}]: must be a MapfAgent (got {type(a).__name__})")
            if a.agent_id in seen:
                raise MapfError(f"agents[{k}].agent_id: {a.agent_id!r} repeats agents"
                                f"[{seen[a.agent_id]}]")
            seen[a.agent_id] = k
            for name, node in (("start", a.start), ("goal", a.goal)):
                if isinstance(node, bool) or not isinstance(node, int) or not 0 <= node < n:
                    raise MapfError(f"agents[{k}].{name}: {node!r} is not a node id 0..{n - 1}")
            for u in self.conflict_set(a.start):
                if u in starts:
                    raise MapfError(f"agents[{k}].start: node {a.start} of {a.agent_id!r} "
                                    f"collides with the start of {starts[u]!r}")
            if a.goal in goals:
                raise MapfError(f"agents[{k}].goal: node {a.goal} is also the goal of "
                                f"{goals[a.goal]!r}")
            starts[a.start] = a.agent_id
            goals[a.goal] = a.agent_id

    @property
    def node_count(self) -> int:
        return len(self.graph)

    @property
    def limit(self) -> int:
        """The last time step at which conflicts count: min(window, max_steps)."""
        return self.max_steps if self.window is None else min(self.window, self.max_steps)

    def conflict_set(self, v: int) -> tuple[int, ...]:
        """Nodes that may not be occupied while v is (always includes v)."""
        return (v,) if self.conflicts is None else self.conflicts[v]


def _normalise_conflicts(conflicts: Iterable[Iterable[int]] | None,
                         n: int) -> tuple[tuple[int, ...], ...] | None:
    if conflicts is None:
        return None
    rows = [set(int(u) for u in row) for row in conflicts]
    if len(rows) != n:
        raise MapfError(f"conflicts: needs one entry per node ({n}), got {len(rows)}")
    for v, row in enumerate(rows):
        for u in row:
            if not 0 <= u < n:
                raise MapfError(f"conflicts[{v}]: {u} is not a node id 0..{n - 1}")
            if u != v and v not in rows[u]:
                raise MapfError(f"conflicts: not symmetric ({u} in conflicts[{v}] but {v} "
                                f"not in conflicts[{u}])")
        row.add(v)
    return tuple(tuple(sorted(row)) for row in rows)


def from_networkx(graph: Any, agents: Iterable[tuple[str, Hashable, Hashable]],
                  conflicts: Mapping[Hashable, Iterable[Hashable]] | None = None,
                  window: int | None = None, max_steps: int = DEFAULT_MAX_STEPS,
                  ) -> tuple[MapfProblem, tuple[Hashable, ...]]:
    """A problem on a networkx graph; returns it and the label of each node id.

    Node ids follow `graph.nodes` order; `agents` are (agent_id, start, goal) by label.
    A directed graph keeps its arc directions; an undirected edge is a move both ways.
    """
    labels = tuple(graph.nodes)
    index = {label: i for i, label in enumerate(labels)}

    def node(label: Hashable, where: str) -> int:
        try:
            return index[label]
        except KeyError:
            raise MapfError(f"{where}: {label!r} is not a node of the graph") from None

    adj = tuple(tuple(index[u] for u in graph.neighbors(v) if u != v) for v in labels)
    mapf_agents = tuple(MapfAgent(str(aid), node(s, f"agents[{aid!r}].start"),
                                  node(g, f"agents[{aid!r}].goal"))
                        for aid, s, g in agents)
    conf = None
    if conflicts is not None:
        conf = tuple(tuple(node(u, f"conflicts[{v!r}]") for u in conflicts.get(v, ()))
                     for v in labels)
    return MapfProblem(adj, mapf_agents, conf, window, max_steps), labels


__all__ = ["DEFAULT_MAX_STEPS", "MapfAgent", "MapfError", "MapfProblem", "from_networkx"]
