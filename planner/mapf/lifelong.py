"""Lifelong MAPF by rolling-horizon replanning (RHCR; Li et al., AAAI 2021).

Every `replan_every` (h) steps the solver plans all agents from where they
stand to their current goals, with conflicts counted only in the first
`window` (w >= h) steps; the agents execute the first h steps of the plan and
the rest is thrown away. An agent standing on its goal after a step has done
that task and at once draws a new goal; it follows its old plan (parked on
the old goal) until the next replanning.

Tasks: goals are drawn uniformly from a caller-given set of task locations
(`shelf_side_cells` for warehouse maps, or any free cells), never the agent's
own cell nor another agent's goal (MapfProblem needs distinct goals). Agent k
draws from its own child generator of the `rng` passed in, so every solver
sees the same starts and the same stream of candidate tasks per agent; a
candidate that is taken at that moment is skipped, which is the only way the
streams of two runs can drift apart.

A round whose solver fails (budget spent, no ordering found) is recorded and
every agent waits in place for it, which is always collision-free. The next
round lists the agents in a fresh random order (from a generator of its own),
so a deterministic solver does not fail the same way forever.

Executed steps are checked independently of the solver: two agents on one
node, two agents swapping along an edge, or a move that is not an edge or a
wait are counted, never trusted away.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from planner.mapf.movingai import GridGraph
from planner.mapf.pbs import MapfResult, Stop, pbs, prioritised
from planner.mapf.problem import MapfAgent, MapfError, MapfProblem
from planner.mapf.space_time import DistanceCache

Graph = tuple[tuple[int, ...], ...]
Solver = Callable[[MapfProblem, Stop, DistanceCache], MapfResult]


def solve_pbs(problem: MapfProblem, stop: Stop, cache: DistanceCache) -> MapfResult:
    """Windowed PBS, as RHCR uses it."""
    return pbs(problem, stop, cache)


def solve_prioritised(problem: MapfProblem, stop: Stop, cache: DistanceCache) -> MapfResult:
    """The fixed-order baseline: agents in the order the round lists them."""
    return prioritised(problem, stop=stop, cache=cache)


@dataclass(frozen=True)
class LifelongParams:
    """A run: `agents` agents for `steps` steps, replanning every `replan_every` steps with
    conflicts counted `window` steps ahead; each round's paths may take `max_steps` steps.
    `max_seconds` caps the run's total planning time (None: no cap); past it the run ends
    unfinished."""

    agents: int
    steps: int = 500
    replan_every: int = 5
    window: int = 10
    max_steps: int = 512
    max_seconds: float | None = None

    def __post_init__(self) -> None:
        for name in ("agents", "steps", "replan_every", "max_steps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise MapfError(f"LifelongParams.{name}: must be an int >= 1 (got {v!r})")
        # Executed steps must lie inside the window, or nothing checked them.
        if isinstance(self.window, bool) or not isinstance(self.window, int) \
                or self.window < self.replan_every:
            raise MapfError(f"LifelongParams.window: must be an int >= replan_every "
                            f"({self.replan_every}) (got {self.window!r})")
        if self.max_steps <= self.window:
            raise MapfError(f"LifelongParams.max_steps: must exceed window ({self.window}) "
                            f"(got {self.max_steps})")
        if self.max_seconds is not None and not self.max_seconds >= 0:
            raise MapfError(f"LifelongParams.max_seconds: must be None or >= 0 "
                            f"(got {self.max_seconds!r})")


@dataclass(frozen=True)
class LifelongResult:
    """What a run did. `steps` were executed (all of them when `finished`); `failures`
    holds "t=<step>: <reason>" for each failed round."""

    steps: int
    goals_reached: int
    rounds: int
    failed_rounds: int
    plan_seconds: tuple[float, ...]
    longest_wait: int  # most consecutive steps any agent stood still
    collisions: int  # vertex and swap conflicts in executed steps
    invalid_moves: int  # executed moves that are neither an edge nor a wait
    finished: bool
    failures: tuple[str, ...]

    @property
    def throughput(self) -> float:
        """Goals reached per 100 executed steps."""
        return 100.0 * self.goals_reached / self.steps if self.steps else 0.0

    @property
    def mean_plan_seconds(self) -> float:
        return sum(self.plan_seconds) / len(self.plan_seconds) if self.plan_seconds else 0.0

    @property
    def max_plan_seconds(self) -> float:
        return max(self.plan_seconds, default=0.0)


def shelf_side_cells(grid: GridGraph) -> tuple[int, ...]:
    """Free cells with a blocked 4-neighbour inside the map (not its outer border): the
    pick faces of a warehouse map's shelves."""
    blocked = grid.ids < 0
    inner = np.zeros_like(blocked)
    inner[1:-1, 1:-1] = blocked[1:-1, 1:-1]
    near = np.zeros_like(blocked)
    near[1:, :] |= inner[:-1, :]
    near[:-1, :] |= inner[1:, :]
    near[:, 1:] |= inner[:, :-1]
    near[:, :-1] |= inner[:, 1:]
    return tuple(sorted(int(v) for v in grid.ids[near & ~blocked]))


def simulate(graph: Graph, tasks: Sequence[int], solver: Solver, params: LifelongParams,
             rng: np.random.Generator, stop: Stop, cache: DistanceCache | None = None,
             ) -> LifelongResult:
    """Run `params.agents` agents on `graph` (adjacency) serving goals drawn from `tasks`.

    Starts are distinct task locations drawn from `rng`; `stop` bounds each round's
    solve. Every task must be reachable from the first (on an undirected grid that makes
    them mutually reachable). `cache` (for this graph) may be shared between runs to
    save BFS work, at the memory cost of one table per goal ever drawn.
    """
    tasks = _check_tasks(graph, tasks, params.agents)
    cache = cache or DistanceCache(graph)
    # Child generators: one per agent's task stream, one for the planning order.
    *streams, order_rng = rng.spawn(params.agents + 1)
    pos = [tasks[int(i)] for i in rng.choice(len(tasks), size=params.agents, replace=False)]
    goals: list[int] = []
    for k in range(params.agents):
        goals.append(_draw(streams[k], tasks, pos[k], goals))
    order = list(range(params.agents))
    waited = [0] * params.agents
    longest = reached = collisions = invalid = failed = 0
    seconds: list[float] = []
    failures: list[str] = []
    t = 0
    while t < params.steps:
        if params.max_seconds is not None and sum(seconds) >= params.max_seconds:
            break
        problem = MapfProblem(graph, tuple(MapfAgent(f"a{k}", pos[k], goals[k]) for k in order),
                              None, params.window, params.max_steps)
        t0 = time.perf_counter()
        result = solver(problem, stop, cache)
        seconds.append(time.perf_counter() - t0)
        if result.paths is not None:
            plans = [result.paths[f"a{k}"] for k in range(params.agents)]
        else:
            failed += 1
            failures.append(f"t={t}: {result.reason}")
            plans = [(p,) for p in pos]
            order = [int(k) for k in order_rng.permutation(params.agents)]
        invalid += sum(p[0] != v for p, v in zip(plans, pos, strict=True))
        for s in range(1, min(params.replan_every, params.steps - t) + 1):
            nxt = [p[min(s, len(p) - 1)] for p in plans]
            collisions += step_collisions(pos, nxt)
            invalid += sum(u != v and v not in graph[u] for u, v in zip(pos, nxt, strict=True))
            for k in range(params.agents):
                waited[k] = waited[k] + 1 if nxt[k] == pos[k] else 0
            longest = max(longest, *waited)
            pos = nxt
            t += 1
            for k in range(params.agents):
                if pos[k] == goals[k]:
                    reached += 1
                    goals[k] = _draw(streams[k], tasks, pos[k], goals)
    return LifelongResult(t, reached, len(seconds), failed, tuple(seconds), longest,
                          collisions, invalid, t >= params.steps, tuple(failures))


def step_collisions(before: Sequence[int], after: Sequence[int]) -> int:
    """Vertex conflicts (pairs sharing a node after the step) plus edge swaps in one step."""
    count = 0
    at: dict[int, int] = {}
    for v in after:
        count += at.get(v, 0)
        at[v] = at.get(v, 0) + 1
    moves = {(u, v) for u, v in zip(before, after, strict=True) if u != v}
    # Each swapping pair holds both (u, v) and (v, u); count it once.
    count += sum((v, u) in moves for u, v in moves) // 2
    return count


def _draw(stream: np.random.Generator, tasks: Sequence[int], here: int,
          taken: Sequence[int]) -> int:
    """A task location other than `here` and the goals in `taken` (skipping the rest)."""
    busy = set(taken)
    while True:
        g = tasks[int(stream.integers(len(tasks)))]
        if g != here and g not in busy:
            return g


def _check_tasks(graph: Graph, tasks: Sequence[int], agents: int) -> tuple[int, ...]:
    out = tuple(sorted(set(int(v) for v in tasks)))
    if len(out) < agents + 2:
        # Starts need `agents` cells; each draw must avoid its own cell and the others' goals.
        raise MapfError(f"tasks: {len(out)} distinct locations, need at least agents + 2 "
                        f"= {agents + 2}")
    bad = [v for v in out if not 0 <= v < len(graph)]
    if bad:
        raise MapfError(f"tasks: {bad[:5]} are not node ids 0..{len(graph) - 1}")
    seen = _reachable(graph, out[0])
    far = [v for v in out if v not in seen]
    if far:
        raise MapfError(f"tasks: {far[:5]} cannot be reached from task {out[0]}")
    return out


def _reachable(graph: Graph, start: int) -> set[int]:
    seen = {start}
    todo = [start]
    while todo:
        for u in graph[todo.pop()]:
            if u not in seen:
                seen.add(u)
                todo.append(u)
    return seen


__all__ = ["LifelongParams", "LifelongResult", "Solver", "shelf_side_cells", "simulate",
           "solve_pbs", "solve_prioritised", "step_collisions"]
