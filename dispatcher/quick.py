"""Which robots a quick run plans: those near the work it places (pure).

A quick run places what waits (a new order, a lost robot's tasks) by insertion
into the plans as they stand. Planning every robot for it cost a leg table from
every robot's pose and a reservation check of every plan it touched: at 200
robots a new order waited 2 to 7 s for its first plan (issue 17). A task is
almost always best inserted into a robot near its station, so a quick run plans
only, per task to place, the `NEAR_ROBOTS` robots nearest to its station and the
`IDLE_ROBOTS` nearest of those holding no task, plus every robot that must be
replanned anyway (`triggered`). The others are held: they keep their plans and
tasks, and the new plans are reserved against them as they drive. With so much to
place that this would pick about every robot anyway, every robot is planned. The
full run that follows plans everyone.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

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
    free = sorted((v for v in views if not v.frozen), key=lambda v: v.robot_id)
    if len(place) * (NEAR_ROBOTS + IDLE_ROBOTS) >= len(free):
        return None  # so much to place that it would take about every robot anyway
    # One distance matrix, tasks by robots: a backlog may put hundreds of tasks to place
    # into one run (seen: 17 ms per submitted order at 100 robots, sorting robots per task).
    at = np.asarray([(v.pose.x, v.pose.y) for v in free], dtype=float)
    to = np.asarray([where(t.station) for t in place], dtype=float)
    d = np.hypot(to[:, None, 0] - at[None, :, 0], to[:, None, 1] - at[None, :, 1])
    near = np.argsort(d, axis=1, kind="stable")[:, :NEAR_ROBOTS]
    idle = np.flatnonzero([v.robot_id not in holding for v in free])
    nearest_idle = idle[np.argsort(d[:, idle], axis=1, kind="stable")[:, :IDLE_ROBOTS]] \
        if idle.size else np.empty((len(place), 0), dtype=np.int64)
    movers.update(free[int(i)].robot_id for i in np.unique(np.concatenate(
        [near.ravel(), nearest_idle.ravel()])))
    return movers


__all__ = ["IDLE_ROBOTS", "NEAR_ROBOTS", "quick_movers"]
