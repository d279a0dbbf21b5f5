"""Plans bounded by construction: what one message to an agent can carry (pure).

A plan past the model's limits (5,000 waypoints, 200 tasks) raised inside the core
after its state had half changed, and one under them could still exceed the
agents' 256 KiB payload limit and be refused without a revision. The dispatcher
now cuts every plan to a horizon before it builds the message: the first
MAX_SENT_WAYPOINTS waypoints and the tasks served within them; what is cut stays
in the pool and comes back in a later plan as the robot moves on.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from schemas.common import MAX_PAYLOAD_BYTES
from schemas.robot import MAX_PLAN_TASKS, Plan, PlanTask, Waypoint

MAX_SENT_WAYPOINTS = 2500  # about 70 bytes each as JSON: a third of the payload limit


def horizon(waypoints: Sequence[Waypoint], tasks: Sequence[PlanTask],
            max_waypoints: int = MAX_SENT_WAYPOINTS
            ) -> tuple[tuple[Waypoint, ...], tuple[PlanTask, ...]]:
    """The waypoints and tasks of a plan cut to `max_waypoints` and MAX_PLAN_TASKS.

    A task is kept only with its hold (the waypoint after its stop), so a robot never
    leaves a cut plan in the middle of a service."""
    if len(waypoints) <= max_waypoints and len(tasks) <= MAX_PLAN_TASKS:
        return tuple(waypoints), tuple(tasks)
    n = min(len(waypoints), max_waypoints)
    kept = [t for t in tasks if t.waypoint_index + 1 < n][:MAX_PLAN_TASKS]
    if kept and len(kept) < len(tasks):
        n = min(n, max(t.waypoint_index for t in kept) + 2)
    return tuple(waypoints[:n]), tuple(kept)


def fitted(make: Callable[[Sequence[Waypoint], Sequence[PlanTask]], Plan],
           waypoints: Sequence[Waypoint], tasks: Sequence[PlanTask]) -> Plan:
    """The plan `make` builds from the horizon, halved until its encoding fits a message."""
    limit = MAX_SENT_WAYPOINTS
    while True:
        wps, kept = horizon(waypoints, tasks, limit)
        plan = make(wps, kept)
        if len(plan.to_bytes()) <= MAX_PAYLOAD_BYTES or limit <= 2:
            return plan
        limit //= 2


__all__ = ["MAX_SENT_WAYPOINTS", "fitted", "horizon"]
