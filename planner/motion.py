"""Robot motion model shared by the planner, the reservation table and the simulated agent.

A robot drives straight runs with a trapezoidal speed profile from rest to rest
(max speed, acceleration, deceleration) and turns in place at the rotation
rate between runs, so turning is never free (paper f3/f4). Both the schedule
the dispatcher publishes and the agent's simulation come from these functions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from schemas.config import Kinematics

HEADING_EPS = 1e-3  # rad; smaller heading changes are treated as straight (no stop)


def wrap_angle(a: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    w = math.fmod(a + math.pi, 2 * math.pi)
    if w <= 0:
        w += 2 * math.pi
    return w - math.pi


def rotation_time(dtheta: float, kin: Kinematics) -> float:
    """Seconds to turn in place by `dtheta` (shortest direction)."""
    return abs(wrap_angle(dtheta)) / kin.rotation_rate


def run_time(length: float, kin: Kinematics) -> float:
    """Seconds to drive `length` metres from rest to rest (trapezoid, or triangle if short)."""
    if length <= 0:
        return 0.0
    v, a, d = kin.max_speed, kin.max_accel, kin.max_decel
    ramp = v * v / (2 * a) + v * v / (2 * d)
    if length >= ramp:
        return v / a + v / d + (length - ramp) / v
    # Triangle: peak speed where accel and decel distances fill the run.
    peak = math.sqrt(2 * length * a * d / (a + d))
    return peak / a + peak / d


def time_at_distance(s: float, length: float, kin: Kinematics) -> float:
    """Seconds after the start of a rest-to-rest run of `length` until distance `s` is covered."""
    s = min(max(s, 0.0), length)
    if length <= 0:
        return 0.0
    v, a, d = kin.max_speed, kin.max_accel, kin.max_decel
    ramp = v * v / (2 * a) + v * v / (2 * d)
    peak = v if length >= ramp else math.sqrt(2 * length * a * d / (a + d))
    s_acc = peak * peak / (2 * a)
    s_dec = peak * peak / (2 * d)
    t_acc = peak / a
    if s <= s_acc:
        return math.sqrt(2 * s / a)
    cruise = length - s_acc - s_dec
    if s <= s_acc + cruise:
        return t_acc + (s - s_acc) / peak
    t_cruise = cruise / peak if peak > 0 else 0.0
    rem = length - s  # distance still to go while decelerating
    return t_acc + t_cruise + (peak / d - math.sqrt(2 * rem / d))


def distance_at_time(t: float, length: float, kin: Kinematics) -> tuple[float, float]:
    """(distance covered, speed) `t` seconds into a rest-to-rest run of `length`."""
    total = run_time(length, kin)
    if t <= 0 or length <= 0:
        return 0.0, 0.0
    if t >= total:
        return length, 0.0
    v, a, d = kin.max_speed, kin.max_accel, kin.max_decel
    ramp = v * v / (2 * a) + v * v / (2 * d)
    peak = v if length >= ramp else math.sqrt(2 * length * a * d / (a + d))
    t_acc = peak / a
    t_dec_start = total - peak / d
    if t <= t_acc:
        return 0.5 * a * t * t, a * t
    s_acc = peak * peak / (2 * a)
    if t <= t_dec_start:
        return s_acc + peak * (t - t_acc), peak
    tr = total - t
    return length - 0.5 * d * tr * tr, d * tr


@dataclass(frozen=True)
class TimedPoint:
    """A pose with the fleet time the robot is planned to be there."""

    x: float
    y: float
    theta: float
    t: float
    reverse: bool = False
    """Reached rear first: the body faces `theta`, opposite to the direction of travel."""


def heading(p: np.ndarray, q: np.ndarray) -> float:
    return math.atan2(float(q[1] - p[1]), float(q[0] - p[0]))


def time_path(
    xy: np.ndarray, start_theta: float, start_time: float, kin: Kinematics,
    allow_reverse: bool = False,
) -> list[TimedPoint]:
    """Schedule a polyline: turn in place at each corner, drive each straight run rest to rest.

    Points inside a straight run get the time the trapezoid reaches them, so a
    reservation table sees where the robot really is. The heading of a point is
    the heading the robot has when it arrives there (the first point keeps
    `start_theta`; the robot turns there before leaving). With `allow_reverse`
    a run is driven rear first when that needs less turning (a robot backing
    away from a jam, where it may have no room to turn).
    """
    pts = np.asarray(xy, dtype=float)
    if len(pts) == 0:
        return []
    out = [TimedPoint(float(pts[0, 0]), float(pts[0, 1]), start_theta, start_time)]
    t, theta = start_time, start_theta
    i = 0
    n = len(pts)
    while i < n - 1:
        # Skip zero-length steps (repeated points), they carry no heading.
        if np.allclose(pts[i], pts[i + 1]):
            out.append(TimedPoint(float(pts[i + 1, 0]), float(pts[i + 1, 1]), theta, t))
            i += 1
            continue
        h = heading(pts[i], pts[i + 1])
        back = allow_reverse and abs(wrap_angle(h + math.pi - theta)) < abs(wrap_angle(h - theta))
        face = wrap_angle(h + math.pi) if back else h
        t += rotation_time(face - theta, kin)
        theta = face
        # Extend the run while the direction stays the same.
        j = i + 1
        while j < n - 1 and not np.allclose(pts[j], pts[j + 1]) and \
                abs(wrap_angle(heading(pts[j], pts[j + 1]) - h)) < HEADING_EPS:
            j += 1
        seg = np.linalg.norm(np.diff(pts[i : j + 1], axis=0), axis=1)
        length = float(seg.sum())
        cum = np.cumsum(seg)
        for k in range(i + 1, j + 1):
            tk = t + time_at_distance(float(cum[k - i - 1]), length, kin)
            out.append(TimedPoint(float(pts[k, 0]), float(pts[k, 1]), theta, tk, back))
        t += run_time(length, kin)
        i = j
    return out


__all__ = [
    "HEADING_EPS", "TimedPoint", "distance_at_time", "heading", "rotation_time", "run_time",
    "time_at_distance", "time_path", "wrap_angle",
]
