"""Which robots a quick run plans: those near the work it places (pure).

A quick run places what waits (a new order, a lost robot's tasks) by insertion
into the plans as they stand. Planning every robot for it cost a leg table from
every robot's pose and a reservation check of every plan it touched: at 200
robots a new order waited 2 to 7 s for its first plan (issue 17). A task is
almost always best inserted into a robot near its station, so a quick run plans
only, per task to place, the `NEAR_ROBOTS` robots nearest to its station and the
`IDLE_ROBOTS` nearest of those holding no task, plus every robot that must be
replanned anyway (`triggered`). The others are held: they keep their plans and
tasks, and the new plans are reserved against them as they drive. The full run
that follows plans everyone.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from dispatcher.scheduler import OpenTask, RobotView

NEAR_ROBOTS = 4
IDLE_ROBOTS = 2

Where = Callable[[str], tuple[float, float]]


def quick_movers(views: Sequence[RobotView], tasks: Sequence[OpenTask], where: Where
                 ) -> set[str] | None:
    """Ids of the robots a quick run plans; None for all (nothing waits to be placed)."""
    planned = {v.robot_id for v in views if not v.frozen}
    place = [t for t in tasks if t.robot_id not in planned]
    movers = {v.robot_id for v in views if v.triggered and not v.frozen}
    if not place:
        return movers or None
    holding = {t.robot_id for t in tasks if t.robot_id is not None}
    free = [v for v in views if not v.frozen]
    for task in place:
        x, y = where(task.station)
        ranked = sorted(free, key=lambda v: (math.hypot(v.pose.x - x, v.pose.y - y),
                                             v.robot_id))
        movers.update(v.robot_id for v in ranked[:NEAR_ROBOTS])
        idle = [v for v in ranked if v.robot_id not in holding]
        movers.update(v.robot_id for v in idle[:IDLE_ROBOTS])
    return movers


__all__ = ["IDLE_ROBOTS", "NEAR_ROBOTS", "quick_movers"]
