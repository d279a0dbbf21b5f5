"""Plans built the way the planner builds them (planner.motion.time_path), for agent tests."""

from __future__ import annotations

import numpy as np

from planner.motion import time_path
from schemas.config import Kinematics
from schemas.orders import TimeWindow
from schemas.robot import Plan, PlanTask, Waypoint


def timed_plan(robot_id: str, xy: list[tuple[float, float]], start_theta: float, t0: float,
               kin: Kinematics, plan_id: str = "p1", revision: int = 0,
               holds: dict[int, float] | None = None,
               tasks: list[tuple[int, float, float]] | None = None) -> Plan:
    """A plan over `xy` scheduled by time_path from `t0`.

    `holds[i] = seconds` inserts a hold after point i (a duplicate waypoint), as
    the reservation table does; `tasks` are (point index, window earliest,
    service time): the task waypoint at arrival and a duplicate at
    max(arrival, earliest) + service, as the planner emits them.
    """
    holds = dict(holds or {})
    task_at = {i: (e, s) for i, e, s in (tasks or [])}
    waypoints: list[Waypoint] = []
    plan_tasks: list[PlanTask] = []
    t, theta = t0, start_theta
    pts = np.asarray(xy, dtype=float)
    i = 0
    while i < len(pts):
        # Schedule from point i on; cut at the next point that holds or serves.
        j = next((k for k in range(i + 1, len(pts)) if k in holds or k in task_at), len(pts) - 1)
        seg = time_path(pts[i: j + 1], theta, t, kin)
        start = 1 if waypoints else 0
        for tp in seg[start:]:
            waypoints.append(Waypoint(x=tp.x, y=tp.y, theta=tp.theta, t=tp.t))
        t, theta = seg[-1].t, seg[-1].theta
        last = waypoints[-1]
        if j in task_at:
            earliest, service = task_at[j]
            plan_tasks.append(PlanTask(task_id=f"task{j}", order_id=f"order{j}",
                                       waypoint_index=len(waypoints) - 1,
                                       window=TimeWindow(earliest=earliest, latest=earliest + 1e4),
                                       service_time=service))
            t = max(t, earliest) + service
            waypoints.append(Waypoint(x=last.x, y=last.y, theta=last.theta, t=t))
        if j in holds:
            t += holds[j]
            waypoints.append(Waypoint(x=last.x, y=last.y, theta=last.theta, t=t))
        if j == len(pts) - 1:
            break
        i = j
    return Plan(robot_id=robot_id, plan_id=plan_id, revision=revision, waypoints=waypoints,
                tasks=plan_tasks, stamp=t0)
