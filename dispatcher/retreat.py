"""A robot backs off to let others pass: the nearest free roadmap node off their way (pure).

Used to break a traffic deadlock (`dispatcher.deadlock`): the yielding robot drives
over the roadmap to the nearest node at least `clearance` from every point the
other robots of the deadlock occupy or will drive through next, without passing
through any of them, and holds there. Nodes are ranked by path length from the
robot, so it backs off as little as it can. Its first node is the nearest, or
another as near as the ends of the edge it stopped on: the nearest may lie
towards the robot it must get away from.

A retreat is offered only if the robot's agent will drive it: its safety layer
(`robot_agent.core`, the rule mirrored here with the same footprint test) stops
any move that sweeps into a peer's footprint grown by the safety margin, except
one that moves away from a peer it is already too close to. A robot jammed
against another often cannot even turn in place (seen in benchmarks/dense.py:
the robot chosen backed off 70 times without moving), so it backs away rear
first (`Waypoint.reverse`) where that needs less turning; if it still cannot,
another robot of the deadlock must go.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from planner.errors import PlannerError
from planner.footprint import PoseT, overlap, swept
from planner.motion import SAME_POINT, TimedPoint, time_path, wrap_angle
from planner.problem import RoadmapLike
from schemas.config import Footprint, Kinematics

MAX_RETREAT_M = 15.0  # farther than this is no back-off but a trip: let the planner decide
MAX_CANDIDATES = 48  # paths tried, shortest first, for one its agent will drive
SAME_RAD = 1e-6  # rad; with SAME_POINT: poses this close are one (no move to check)
START_M = 0.6  # a back-off's first node: the nearest, or another this near (both ends of
# the edge a robot stopped on: a diagonal of the 0.5 m lattice is 0.71 m)

Point = tuple[float, float]


@dataclass(frozen=True)
class Peer:
    """Another robot of the deadlock: where it stands and where it drives next."""

    footprint: Footprint
    pose: PoseT
    ahead: tuple[Point, ...] = ()


def retreat(roadmap: RoadmapLike, pose: PoseT, now: float, kin: Kinematics,
            footprint: Footprint, peers: Sequence[Peer], clearance: float, margin: float,
            hold_s: float) -> list[TimedPoint] | None:
    """The timed drive from `pose` to the nearest node clear of the `peers`, then a hold
    of `hold_s`; None when the robot is clear already, or no such node is in reach by a
    path its agent would drive (safety `margin`). A nearer node whose path the agent
    would refuse (a diagonal start needs a turn) gives way to a farther one (straight
    back)."""
    for path in _retreat_paths(roadmap, pose, now, kin, [(p.pose[0], p.pose[1]) for p in peers],
                               [a for p in peers for a in p.ahead], clearance, hold_s):
        if drivable(pose, path, footprint, peers, margin):
            return path
    return None


def _retreat_paths(roadmap: RoadmapLike, pose: PoseT, now: float, kin: Kinematics,
                   others_now: Sequence[Point], others_ahead: Sequence[Point],
                   clearance: float, hold_s: float) -> Iterator[list[TimedPoint]]:
    """Timed paths to the clear nodes, shortest first (none when already clear)."""
    pos = np.asarray(roadmap.positions)
    starts = _start_nodes(roadmap, pos, pose)
    avoid = np.asarray(list(others_now) + list(others_ahead), dtype=float).reshape(-1, 2)
    if not starts or avoid.shape[0] == 0:
        return
    gap = _gaps(pos, avoid)
    if gap[starts[0]] >= clearance:
        return  # it is not in their way: backing off would not help
    now_pts = np.asarray(others_now, dtype=float).reshape(-1, 2)
    through = _gaps(pos, now_pts) if now_pts.shape[0] else np.full(len(pos), math.inf)
    found: list[tuple[float, int, dict[int, int]]] = []
    adj = _adjacency(roadmap)
    # The robots in the way are obstacles: no path through where they stand. The disc is
    # half the clearance, not all of it: robots jammed side by side 0.5 m apart must be
    # able to back out past each other, and `drivable` checks the real footprints.
    blocked = through < clearance / 2
    for start in starts:
        first = math.hypot(pos[start][0] - pose[0], pos[start][1] - pose[1])
        dist, pred = _reach(adj, start, blocked, MAX_RETREAT_M)
        found += [(first + d, n, pred) for n, d in dist.items() if gap[n] >= clearance]
    found.sort(key=lambda c: (c[0], c[1]))
    for _, end_node, pred in found[:MAX_CANDIDATES]:
        nodes = _path(pred, end_node)
        xy = np.vstack([[pose[0], pose[1]], pos[np.asarray(nodes, dtype=np.int64)]])
        keep = np.r_[True, np.hypot(*(xy[1:] - xy[:-1]).T) > SAME_POINT]
        timed = time_path(xy[keep], pose[2], now, kin, allow_reverse=True)
        end = timed[-1]
        yield [*timed, TimedPoint(end.x, end.y, end.theta, end.t + hold_s, end.reverse)]


Adjacency = list[list[tuple[int, float]]]
_ADJACENCY: dict[int, tuple[object, Adjacency]] = {}


def _adjacency(roadmap: RoadmapLike) -> Adjacency:
    """Each node's (neighbour, edge length) pairs, built once per roadmap graph.

    A networkx subgraph view and its Dijkstra cost 31 ms a search at 200 robots, and a
    parked robot moved aside tries up to four (benchmarks/fleet_load.py: 151 ms a
    back-off, all of it on the dispatcher's loop)."""
    g = roadmap.graph
    hit = _ADJACENCY.get(id(g))
    if hit is not None and hit[0] is g:
        return hit[1]
    adj: Adjacency = [[] for _ in range(g.number_of_nodes())]
    for u, v, length in g.edges(data="length"):
        adj[u].append((v, float(length)))
        adj[v].append((u, float(length)))
    if len(_ADJACENCY) > 8:
        _ADJACENCY.clear()  # a process holds one roadmap, tests a few: never grows
    _ADJACENCY[id(g)] = (g, adj)
    return adj


def _reach(adj: Adjacency, start: int, blocked: np.ndarray, cutoff: float
           ) -> tuple[dict[int, float], dict[int, int]]:
    """Dijkstra from `start` up to `cutoff` m, never entering a `blocked` node:
    (distance, predecessor) of every node reached."""
    dist = {start: 0.0}
    pred: dict[int, int] = {}
    heap = [(0.0, start)]
    done: set[int] = set()
    while heap:
        d, u = heapq.heappop(heap)
        if u in done:
            continue
        done.add(u)
        for v, w in adj[u]:
            nd = d + w
            if nd <= cutoff and not blocked[v] and nd < dist.get(v, math.inf):
                dist[v] = nd
                pred[v] = u
                heapq.heappush(heap, (nd, v))
    return dist, pred


def _path(pred: dict[int, int], node: int) -> list[int]:
    path = [node]
    while path[-1] in pred:
        path.append(pred[path[-1]])
    return path[::-1]


def _start_nodes(roadmap: RoadmapLike, pos: np.ndarray, pose: PoseT) -> list[int]:
    """The nodes a back-off may drive to first, nearest first: the nearest, and the
    others within `START_M`. A robot stopped half way along an edge towards the peer has
    its nearest node ahead, into the peer; the edge's other end is behind it (seen in
    benchmarks/dense.py, seed 85: two robots 0.74 m apart, neither able to back off, for
    50 fleet s)."""
    try:
        nearest = roadmap.nearest_node(pose[0], pose[1])
    except PlannerError:
        return []  # off the roadmap: no back-off from here
    d = np.hypot(pos[:, 0] - pose[0], pos[:, 1] - pose[1])
    near = [int(n) for n in np.argsort(d, kind="stable")[:16] if d[n] <= START_M]
    return [nearest, *(n for n in near if n != nearest)]


def drivable(pose: PoseT, path: Sequence[TimedPoint], fp: Footprint, peers: Sequence[Peer],
              margin: float) -> bool:
    """The agent's safety rule allows every move of `path` near the peers' current poses:
    turn in place at each point, then drive to the next (rear first when marked
    `reverse`), never sweeping into a peer unless moving away from one it is
    already too close to."""
    poses = turns(pose, path)
    for a, b in zip(poses, poses[1:], strict=False):
        if _dist(a, b) <= SAME_POINT and abs(wrap_angle(b[2] - a[2])) <= SAME_RAD:
            continue  # no move (a heading from atan2 may differ from the stored one by 1 ulp)
        for p in peers:
            q = p.pose
            reach = fp.bounding_radius + p.footprint.bounding_radius + margin
            if min(_dist(a, q), _dist(b, q)) > reach + _dist(a, b):
                continue
            if not any(overlap(fp, s, p.footprint, q, margin) for s in swept(a, b)):
                continue
            if overlap(fp, a, p.footprint, q, margin) and _dist(b, q) > _dist(a, q):
                continue  # already too close: moving away is allowed
            return False
    return True


def turns(pose: PoseT, path: Sequence[TimedPoint]) -> list[PoseT]:
    """The poses a robot at `pose` passes driving `path` as its agent does: a turn in
    place at each point to the heading of the next move (its reverse when driven rear
    first), then the move."""
    poses: list[PoseT] = [pose]
    for u, v in zip(path, path[1:], strict=False):
        moves = math.hypot(v.x - u.x, v.y - u.y) > SAME_POINT
        heading = math.atan2(v.y - u.y, v.x - u.x) if moves else poses[-1][2]
        if v.reverse:
            heading = wrap_angle(heading + math.pi)  # the agent's Leg.facing
        poses += [(u.x, u.y, heading), (v.x, v.y, heading)]
    return poses


def _dist(a: PoseT, b: PoseT) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def _gaps(pos: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Per node, the distance to the nearest of `pts`."""
    d = np.hypot(pos[:, None, 0] - pts[None, :, 0], pos[:, None, 1] - pts[None, :, 1])
    return np.asarray(d.min(axis=1))


__all__ = ["MAX_RETREAT_M", "Peer", "drivable", "retreat", "turns"]
