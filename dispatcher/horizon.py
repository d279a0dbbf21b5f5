"""Which open tasks a planning run sees: a bounded horizon, not the whole backlog (pure).

Each run plans every task it is given (legs between every pair of them, the ACO
over all of them), so its cost grew with the backlog: a thousand open orders made
every new order wait for a run over a thousand tasks (issue 17). A run now sees
the tasks robots already hold (their plans must keep them) and, up to `per_robot`
tasks per live robot (at least MIN_TASKS in all, held ones counted), the pending
ones due first (earliest `latest`, then earliest `earliest`, then id). The rest
stay pooled, pending and accepted, and come in as tasks finish.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TypeVar

from dispatcher.orders import TaskRecord

MIN_TASKS = 20  # a small fleet still sees a few tasks ahead of what it holds

T = TypeVar("T", bound=TaskRecord)


def within_horizon(tasks: Iterable[T], robots: int, per_robot: int) -> tuple[list[T], int]:
    """The tasks a run plans, in their given order, and how many stay pooled."""
    tasks = list(tasks)
    cap = max(MIN_TASKS, per_robot * robots)
    held = [t for t in tasks if t.robot_id is not None]
    pending = [t for t in tasks if t.robot_id is None]
    room = max(0, cap - len(held))
    if len(pending) <= room:
        return tasks, 0
    urgent = sorted(pending, key=lambda t: (t.window.latest, t.window.earliest, t.order_id,
                                            t.task_id))[:room]
    keep = {id(t) for t in held} | {id(t) for t in urgent}
    return [t for t in tasks if id(t) in keep], len(pending) - room


__all__ = ["MIN_TASKS", "within_horizon"]
