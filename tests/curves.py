"""Blended paths for tests, and their geometry worked out independently of planner.motion:
each move's circle from its chord and curvature."""

from __future__ import annotations

import math

import numpy as np

from planner.blending import blend
from planner.grid import OccupancyGrid
from planner.motion import time_path
from planner.smoothing import shortcut_grid
from schemas.config import Kinematics
from schemas.robot import Plan, Waypoint

Pose = tuple[float, float, float]


def arc(a: np.ndarray, b: np.ndarray, kappa: float) -> tuple[np.ndarray, float, float]:
    """(centre, angle of a about it, signed angle swept) of the arc from a to b of
    curvature `kappa` (left positive), turning less than pi."""
    r = 1.0 / abs(kappa)
    chord = b - a
    c = float(np.hypot(*chord))
    assert c <= 2 * r + 1e-9, (a, b, kappa)
    left = np.array([-chord[1], chord[0]]) / c
    centre = (a + b) / 2 + math.copysign(math.sqrt(max(r * r - c * c / 4, 0.0)), kappa) * left
    ang_a = math.atan2(*(a - centre)[::-1])
    sweep = math.copysign(2 * math.asin(min(c / (2 * r), 1.0)), kappa)
    return centre, ang_a, sweep


def move_poses(xy: np.ndarray, kappa: np.ndarray, step: float) -> list[list[Pose]]:
    """Per move of the path, its poses at most `step` m apart (heading = tangent), both
    ends included."""
    out = []
    for k in range(1, len(xy)):
        a, b = np.asarray(xy[k - 1], float), np.asarray(xy[k], float)
        if kappa[k] == 0.0:
            h = math.atan2(*(b - a)[::-1])
            n = max(2, math.ceil(float(np.hypot(*(b - a))) / step) + 1)
            out.append([(*(a + t * (b - a)), h) for t in np.linspace(0, 1, n)])
            continue
        centre, ang, sweep = arc(a, b, kappa[k])
        r = 1.0 / abs(kappa[k])
        n = max(2, math.ceil(r * abs(sweep) / step) + 1)
        move = []
        for u in np.linspace(0.0, sweep, n):
            q = ang + u
            p = centre + r * np.array([math.cos(q), math.sin(q)])
            move.append((float(p[0]), float(p[1]),
                         math.remainder(q + math.copysign(math.pi / 2, kappa[k]), 2 * math.pi)))
        out.append(move)
    return out


def distance_to(xy: np.ndarray, kappa: np.ndarray, x: float, y: float) -> float:
    """How far (x, y) is from the path (exact on arcs and lines)."""
    best = math.inf
    for k in range(1, len(xy)):
        a, b = np.asarray(xy[k - 1], float), np.asarray(xy[k], float)
        p = np.array([x, y])
        if kappa[k] == 0.0:
            ab = b - a
            u = min(max(float((p - a) @ ab) / max(float(ab @ ab), 1e-18), 0.0), 1.0)
            best = min(best, float(np.hypot(*(p - a - u * ab))))
            continue
        centre, ang, sweep = arc(a, b, kappa[k])
        r = 1.0 / abs(kappa[k])
        q = math.atan2(*(p - centre)[::-1])
        rel = math.remainder(q - ang, 2 * math.pi)
        inside = 0.0 <= rel <= sweep if sweep > 0 else sweep <= rel <= 0.0
        if inside:
            best = min(best, abs(float(np.hypot(*(p - centre))) - r))
        best = min(best, float(np.hypot(*(p - a))), float(np.hypot(*(p - b))))
    return best


def blended_plan(robot_id: str, corners: list[tuple[float, float]], theta0: float, t0: float,
                 kin: Kinematics, plan_id: str = "p1") -> Plan:
    """A plan over the polyline `corners` blended in the open (an empty 10 m map), timed by
    planner.motion as the dispatcher times legs; waypoints carry the curvature."""
    sg = shortcut_grid(OccupancyGrid(np.zeros((100, 100), dtype=bool), 0.1), 0.36)
    xy, kappa = blend(sg, np.asarray(corners, dtype=float), kin)
    timed = time_path(xy, theta0, t0, kin, curvature=kappa)
    wps = [Waypoint(x=p.x, y=p.y, theta=p.theta, t=p.t, curvature=p.curvature) for p in timed]
    return Plan(robot_id=robot_id, plan_id=plan_id, revision=0, waypoints=wps, tasks=[],
                stamp=t0)


__all__ = ["arc", "blended_plan", "distance_to", "move_poses"]
