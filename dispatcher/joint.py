"""A joint plan for robots in a traffic deadlock: PBS on the roadmap around them (pure).

Backing one robot off (`dispatcher.retreat`) needs a free node off the others'
way; in a crowded jam there is none, or the one robot that could go has no room
to turn. Then the robots must move together: some side-step into free nodes,
some back up, one passes. That is multi-agent path finding, solved here by
joint-state A* on the roadmap's nodes near the jam (`planner.mapf.joint_astar`:
complete, for two or three robots), else priority-based search
(`planner.mapf.pbs`, as RHCR does in lifelong warehouses).

- **Who takes part**: the deadlock's robots, each going to a goal a few metres on
  along its plan, and the idle robots near it, each going back to where it
  stands (so PBS may move them aside and back). Robots that serve or drive
  their own plans nearby are obstacles: their nodes are taken out of the graph.
- **Discrete model**: one step is one roadmap edge or a wait; two robots may
  not stand on nodes closer than their radii plus a margin, nor swap ends of an
  edge (`planner.mapf.problem`).
- **Timed plans** in lock step: each move departs at the start of its step (the
  plan holds until then), rear first where that needs less turning, and a step
  lasts as long as its slowest move plus a margin, so each robot is at its node
  by the step's end whatever the others did.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from planner.mapf import Budget, MapfAgent, MapfError, MapfProblem, pbs
from planner.mapf.joint_astar import joint_astar
from planner.motion import SAME_POINT, TimedPoint, time_path
from planner.problem import RoadmapLike
from schemas.config import Kinematics

AREA_M = 6.0  # roadmap nodes this far around the robots' starts and goals form the graph
MAX_STEPS = 80
MAX_NODES = 64  # PBS high-level nodes
JOINT_AGENTS = 3  # joint-state A* branches (degree + 1)^k: only for a few robots
BUDGET_S = 0.1  # wall seconds: the core waits for it (jams are rare)
START_SNAP_M = 0.8  # a start node may be this far from the robot (its first step drives there)
GOAL_SNAP_M = 1.5  # and a goal this far from the point on along its plan
STEP_MARGIN_S = 0.2  # fleet s added to each lock step's slowest move (agents' tick, jitter)


@dataclass(frozen=True)
class Mover:
    """A robot of the joint plan: where it stands, where it must get (x, y)."""

    robot_id: str
    pose: tuple[float, float, float]
    goal: tuple[float, float]
    kinematics: Kinematics
    radius: float


@dataclass(frozen=True)
class JointPlan:
    paths: dict[str, list[TimedPoint]]
    steps: int
    step_s: float
    """Mean fleet s a step takes."""
    ends: float
    """Fleet time the last robot is done."""


def joint_plan(roadmap: RoadmapLike, movers: Sequence[Mover],
               obstacles: Sequence[tuple[float, float, float]], now: float, margin: float,
               budget_s: float = BUDGET_S) -> JointPlan | None:
    """Conflict-free timed paths taking every mover to its goal, or None (no solution in
    the budget, or the robots stand too close to map onto separate nodes).

    `obstacles` are other robots near by, (x, y, radius): their nodes are not used."""
    pos = np.asarray(roadmap.positions, dtype=float)
    reach = 2 * max(m.radius for m in movers) + margin
    starts = _snap(pos, [m.pose[:2] for m in movers], reach, START_SNAP_M)
    goals = _snap(pos, [m.goal for m in movers], reach, GOAL_SNAP_M)
    if starts is None or goals is None:
        return None
    local = _area(pos, [pos[n] for n in starts + goals], AREA_M)
    blocked = _blocked(pos, local, obstacles, max(m.radius for m in movers) + margin)
    index = {int(n): k for k, n in enumerate(local)}
    if any(index.get(n) is None for n in starts + goals) or blocked & set(starts + goals):
        return None
    if starts == goals:
        return None  # nobody has anywhere to go: not a plan
    graph = tuple(tuple(index[u] for u in roadmap.graph.neighbors(int(n))
                        if u in index and u not in blocked) if int(n) not in blocked else ()
                  for n in local)
    conflicts = _conflicts(pos[local], reach)
    try:
        problem = MapfProblem(graph, tuple(MapfAgent(m.robot_id, index[s], index[g])
                                           for m, s, g in zip(movers, starts, goals,
                                                              strict=True)),
                              conflicts, None, MAX_STEPS)
    except MapfError:
        return None  # too close to tell apart on the lattice, or two goals on one node
    result = None
    if len(movers) <= JOINT_AGENTS:
        # Complete: PBS's top robot never waits, so a jam where the one that passes
        # must first let the other step aside has no priority ordering at all.
        result = joint_astar(problem, seconds=budget_s / 2)
    if result is None or not result.solved:
        result = pbs(problem, Budget(max_nodes=MAX_NODES, seconds=budget_s / 2))
    if not result.solved or result.paths is None:
        return None
    nodes = {m.robot_id: [pos[local[v]] for v in result.paths[m.robot_id]] for m in movers}
    paths, ends = _timed(movers, nodes, now)
    steps = max(len(p) for p in nodes.values())
    return JointPlan(paths, steps, (ends - now) / steps, ends)


def _snap(pos: np.ndarray, points: Sequence[Sequence[float]], reach: float, within: float
          ) -> list[int] | None:
    """A node near each point, no two closer than `reach`, nearest first; None if the
    points are too crowded. Jammed robots stand closer than the lattice lets two robots
    stand on nodes (their nearest nodes often conflict), so a start may be a node up to
    `within` away: the first step drives there."""
    out: list[int] = []
    for x, y in points:
        d = np.hypot(pos[:, 0] - x, pos[:, 1] - y)
        near = [int(n) for n in np.argsort(d) if d[n] <= within]
        pick = next((n for n in near
                     if all(math.hypot(*(pos[n] - pos[m])) >= reach for m in out)), None)
        if pick is None:
            return None
        out.append(pick)
    return out


def _area(pos: np.ndarray, around: Sequence[np.ndarray], r: float) -> np.ndarray:
    pts = np.asarray(around, dtype=float).reshape(-1, 2)
    d = np.hypot(pos[:, None, 0] - pts[None, :, 0], pos[:, None, 1] - pts[None, :, 1])
    return np.flatnonzero(d.min(axis=1) <= r)


def _blocked(pos: np.ndarray, local: np.ndarray, obstacles: Sequence[tuple[float, float, float]],
             r: float) -> set[int]:
    out: set[int] = set()
    for x, y, radius in obstacles:
        d = np.hypot(pos[local, 0] - x, pos[local, 1] - y)
        out.update(int(n) for n in local[d < radius + r])
    return out


def _conflicts(pos: np.ndarray, reach: float) -> tuple[tuple[int, ...], ...]:
    d = np.hypot(pos[:, None, 0] - pos[None, :, 0], pos[:, None, 1] - pos[None, :, 1])
    return tuple(tuple(int(u) for u in np.flatnonzero(row < reach)) for row in d)


def _timed(movers: Sequence[Mover], nodes: Mapping[str, Sequence[np.ndarray]], now: float
           ) -> tuple[dict[str, list[TimedPoint]], float]:
    """Timed plans in lock step: step k takes every robot to its k-th node (step 0 is the
    drive from where it stands), all leaving at the step's start; a step lasts as long
    as its slowest move (turn and run, rear first where that turns less) plus a margin.
    So at each step's end every robot is at its node, as the search assumed, whatever
    the others' moves took. Consecutive steps in which one robot alone moves are one
    step: the others stand, so it drives them as one run (seen: a swap of 23 steps,
    most of them one robot passing the other, each stopping at every node). Each holds
    at its goal until the plan ends (returned)."""
    out = {m.robot_id: [TimedPoint(m.pose[0], m.pose[1], m.pose[2], now)] for m in movers}
    kin = {m.robot_id: m.kinematics for m in movers}
    t = now
    for step in _steps(movers, nodes):
        legs: dict[str, list[TimedPoint]] = {}
        for rid, xy in step.items():
            last = out[rid][-1]
            legs[rid] = time_path(np.asarray([[last.x, last.y], *xy]), last.theta, t,
                                  kin[rid], allow_reverse=True)
        for rid, leg in legs.items():
            last = out[rid][-1]
            if t > last.t:
                out[rid].append(TimedPoint(last.x, last.y, last.theta, t, last.reverse))
            out[rid] += leg[1:]
        t = max(leg[-1].t for leg in legs.values()) + STEP_MARGIN_S
    for pts in out.values():
        end = pts[-1]
        pts.append(TimedPoint(end.x, end.y, end.theta, t, end.reverse))
    return out, t


def _steps(movers: Sequence[Mover], nodes: Mapping[str, Sequence[np.ndarray]]
           ) -> list[dict[str, list[np.ndarray]]]:
    """The moves of each lock step, by robot (the nodes it drives through): the search's
    steps, without those where nobody moves, one-robot stretches merged."""
    at = {m.robot_id: np.asarray(m.pose[:2], dtype=float) for m in movers}
    out: list[dict[str, list[np.ndarray]]] = []
    for k in range(max(len(p) for p in nodes.values())):
        step: dict[str, list[np.ndarray]] = {}
        for rid, path in nodes.items():
            xy = np.asarray(path[min(k, len(path) - 1)], dtype=float)
            if math.hypot(*(xy - at[rid])) > SAME_POINT:
                step[rid] = [xy]
                at[rid] = xy
        if not step:
            continue
        if out and len(step) == 1 and set(step) == set(out[-1]):
            (rid,) = step
            out[-1][rid] += step[rid]
        else:
            out.append(step)
    return out


__all__ = ["JointPlan", "Mover", "joint_plan"]
