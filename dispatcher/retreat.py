"""A robot backs off to let others pass: the nearest free roadmap node off their way (pure).

Used to break a traffic deadlock (`dispatcher.deadlock`): the yielding robot drives
over the roadmap to the nearest node at least `clearance` from every point the
other robots of the deadlock occupy or will drive through next, without passing
through any of them, and holds there. Nodes are ranked by path length from the
robot, so it backs off as little as it can.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import networkx as nx
import numpy as np

from planner.errors import PlannerError
from planner.motion import TimedPoint, time_path
from planner.problem import RoadmapLike
from schemas.config import Kinematics

MAX_RETREAT_M = 15.0  # farther than this is no back-off but a trip: let the planner decide

Point = tuple[float, float]


def retreat(roadmap: RoadmapLike, pose: tuple[float, float, float], now: float,
            kin: Kinematics, others_now: Sequence[Point], others_ahead: Sequence[Point],
            clearance: float, hold_s: float) -> list[TimedPoint] | None:
    """The timed drive from `pose` to the nearest node clear of the others, then a hold
    of `hold_s`; None when every such node is out of reach (or the robot is clear)."""
    try:
        start = roadmap.nearest_node(pose[0], pose[1])
    except PlannerError:
        return None
    pos = np.asarray(roadmap.positions)
    avoid = np.asarray(list(others_now) + list(others_ahead), dtype=float).reshape(-1, 2)
    if avoid.shape[0] == 0:
        return None
    gap = _gaps(pos, avoid)
    now_pts = np.asarray(others_now, dtype=float).reshape(-1, 2)
    through = _gaps(pos, now_pts) if now_pts.shape[0] else np.full(len(pos), math.inf)
    # The robots in the way are obstacles: no path through the discs they stand on.
    passable = [n for n in roadmap.graph.nodes if through[n] >= clearance or n == start]
    graph = roadmap.graph.subgraph(passable)
    dist, paths = nx.single_source_dijkstra(graph, start, cutoff=MAX_RETREAT_M,
                                            weight="length")
    if gap[start] >= clearance:
        return None  # it is not in their way: backing off would not help
    clear = [n for n in dist if gap[n] >= clearance]
    if not clear:
        return None
    goal = min(clear, key=lambda n: (dist[n], n))
    xy = np.vstack([[pose[0], pose[1]], pos[np.asarray(paths[goal], dtype=np.int64)]])
    keep = np.r_[True, np.hypot(*(xy[1:] - xy[:-1]).T) > 1e-6]
    timed = time_path(xy[keep], pose[2], now, kin)
    end = timed[-1]
    return [*timed, TimedPoint(end.x, end.y, end.theta, end.t + hold_s)]


def _gaps(pos: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Per node, the distance to the nearest of `pts`."""
    d = np.hypot(pos[:, None, 0] - pts[None, :, 0], pos[:, None, 1] - pts[None, :, 1])
    return np.asarray(d.min(axis=1))


__all__ = ["MAX_RETREAT_M", "retreat"]
