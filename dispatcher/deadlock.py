"""Traffic deadlocks at run time: a wait-for graph from the robots' blocked reports (pure).

Prioritised planning with holds is incomplete: two robots head-on in an aisle, or
three around a crossing, can each wait for the next for ever, replanning without
end (issue 16). An agent that cannot go on says so: its state's mode is `blocked`
and its `replan_requested` event names the robot in its way (`conflict.robots`).
The dispatcher keeps, per robot, who blocks it and since when (`WaitFor`). A cycle
in that graph is a deadlock at once; a robot blocked by the same robot for longer
than a bound is one too (the robot in its way may be parked, or itself stuck
behind something the graph does not see).

Recovery (`dispatcher.retreat`, the core) makes one robot of the deadlock yield:
it backs off to a free node and the others get right of way for a while.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass


@dataclass(frozen=True)
class Blocked:
    """Robot `robot` has been blocked by `by` since fleet time `since`, near (x, y)."""

    robot: str
    by: str
    since: float
    x: float
    y: float


@dataclass(frozen=True)
class Deadlock:
    """Robots that wait for each other (`cycle`) or one robot `stuck` behind another."""

    robots: tuple[str, ...]
    kind: str  # "cycle" | "stuck"
    since: float
    x: float
    y: float

    def describe(self) -> str:
        return (f"{self.kind} of {' -> '.join(self.robots)} at ({self.x:.1f}, {self.y:.1f}) "
                f"since {self.since:.1f} s")


class WaitFor:
    """Who blocks whom: at most one blocker per robot (the latest it reported)."""

    def __init__(self) -> None:
        self.edges: dict[str, Blocked] = {}

    def blocked(self, robot: str, by: str, now: float, x: float, y: float) -> None:
        """`robot` reports `by` in its way; the wait counts from the first such report."""
        if robot == by:
            return
        old = self.edges.get(robot)
        since = old.since if old is not None and old.by == by else now
        self.edges[robot] = Blocked(robot, by, since, x, y)

    def clear(self, robot: str) -> None:
        """`robot` moves again (or is gone): it waits for nobody."""
        self.edges.pop(robot, None)

    def deadlocks(self, now: float, stuck_s: float) -> list[Deadlock]:
        """Every cycle, then every robot blocked past `stuck_s` outside a cycle."""
        found: list[Deadlock] = []
        in_cycle: set[str] = set()
        for cycle in _cycles(self.edges):
            in_cycle.update(cycle)
            first = self.edges[cycle[0]]
            found.append(Deadlock(cycle, "cycle", max(self.edges[r].since for r in cycle),
                                  first.x, first.y))
        for b in sorted(self.edges.values(), key=lambda e: e.robot):
            if b.robot not in in_cycle and now - b.since >= stuck_s:
                found.append(Deadlock((b.robot, b.by), "stuck", b.since, b.x, b.y))
        return found


def _cycles(edges: dict[str, Blocked]) -> Iterable[tuple[str, ...]]:
    """The cycles of a graph with one out-edge per node, each once, from its least robot."""
    done: set[str] = set()
    for start in sorted(edges):
        path: list[str] = []
        seen: dict[str, int] = {}
        r: str | None = start
        while r is not None and r not in done and r not in seen:
            seen[r] = len(path)
            path.append(r)
            nxt = edges.get(r)
            r = nxt.by if nxt is not None else None
        if r is not None and r in seen:
            cycle = path[seen[r]:]
            k = cycle.index(min(cycle))
            yield tuple(cycle[k:] + cycle[:k])
        done.update(path)


__all__ = ["Blocked", "Deadlock", "WaitFor"]
