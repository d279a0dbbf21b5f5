"""Which open tasks a planning run sees: a bounded horizon, not the whole backlog (pure).

Each run plans every task it is given (legs between every pair of them, the ACO
over all of them), so its cost grew with the backlog: a thousand open orders made
every new order wait for a run over a thousand tasks (issue 17). A run now sees
the tasks robots already hold (their plans must keep them) and pending ones,
bounded two ways:

- **in time**: a pending task whose window opens more than `ahead_s` from now stays
  pooled until it is that near (`Horizon.opens_at`). Planned early, it would only
  tie a robot to it, which drives there and waits, for nothing;
- **in count**: up to `per_robot` tasks per live robot (at least MIN_TASKS in all,
  held ones counted), the pending ones due first (earliest `latest`, then earliest
  `earliest`, then first accepted: the given order). The rest stay pooled and come in
  as tasks finish. Ties go by acceptance, not by id: with equal windows, ids decided
  it, and "o100" sorts before "o99", so the earliest orders could stay pooled for good.

Pooled tasks stay pending and accepted.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Generic, NamedTuple, TypeVar

from dispatcher.orders import TaskRecord

MIN_TASKS = 20  # a small fleet still sees a few tasks ahead of what it holds

T = TypeVar("T", bound=TaskRecord)


class Horizon(NamedTuple, Generic[T]):
    chosen: list[T]
    """The tasks a run plans, in their given order."""
    pooled: int
    """Pending tasks left out."""
    opens_at: float
    """When the next task left out for its window comes within the horizon (inf: none)."""


def within_horizon(tasks: Iterable[T], robots: int, per_robot: int, now: float = 0.0,
                   ahead_s: float = math.inf) -> Horizon[T]:
    """The tasks a run at fleet time `now` plans (see the module doc)."""
    tasks = list(tasks)
    cap = max(MIN_TASKS, per_robot * robots)
    held = [t for t in tasks if t.robot_id is not None]
    pending = [t for t in tasks if t.robot_id is None]
    later = [t for t in pending if t.window.earliest - ahead_s > now]
    opens_at = min((t.window.earliest - ahead_s for t in later), default=math.inf)
    soon = [t for t in pending if t.window.earliest - ahead_s <= now]
    room = max(0, cap - len(held))
    # A stable sort: at equal windows the given (acceptance) order decides.
    urgent = sorted(soon, key=lambda t: (t.window.latest, t.window.earliest))[:room]
    if not later and len(urgent) == len(pending):
        return Horizon(tasks, 0, opens_at)
    keep = {id(t) for t in held} | {id(t) for t in urgent}
    return Horizon([t for t in tasks if id(t) in keep], len(pending) - len(urgent), opens_at)


__all__ = ["Horizon", "MIN_TASKS", "within_horizon"]
