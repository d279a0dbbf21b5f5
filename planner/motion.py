"""Robot motion model shared by the planner, the reservation table and the simulated agent.

A robot drives straight runs with a trapezoidal speed profile from rest to rest
(max speed, acceleration, deceleration) and turns in place at the rotation
rate between runs, so turning is never free (paper f3/f4). The schedule the
dispatcher publishes, the leg tables (planner.legs, compiled) and the agent's
simulation (`RunProfile`, which also starts a run at speed) all come from
`trapezoid` and `wrap_angle` here; the angle and same-place conventions live here too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from schemas.config import Kinematics

_Angle = TypeVar("_Angle", float, np.ndarray)

HEADING_EPS = 1e-3  # rad; smaller heading changes are treated as straight (no stop)
SAME_PLACE = 1e-3  # m; waypoints closer than this are one stop for a robot following a plan
# Points closer than SAME_POINT are one point: a step this short is round-off or a
# wait, never a move (path metrics, leg polylines, holds in the reservation table).
# It is not SAME_PLACE: the planner still times, and the dispatcher still checks, a
# real sub-millimetre move, such as a robot's connector onto its nearest node.
SAME_POINT = 1e-6  # m
# time_path's test for a repeated point (a hold, emitted as an exact copy): np.allclose's
# defaults, which legs' compiled timing mirrors. Not SAME_PLACE: a robot's connector
# onto its node can be shorter than a millimetre and is still timed (turn, drive).
# Not SAME_POINT either, though it means the same, because the relative part makes
# it grow with the distance from the origin (0.2 mm at 20 m): a fixed SAME_POINT
# would change the schedule of robots parked that close to a node.
REPEAT_ATOL, REPEAT_RTOL = 1e-8, 1e-5
TWO_PI = 2.0 * math.pi

# The functions on plain floats below are the model itself; planner.legs compiles them
# with numba (numba's cache keys on the caller's file: after editing one, touch legs.py).


def wrap_angle(a: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    w = (a + math.pi) % TWO_PI  # Python's (and numba's) float %: fmod, then into [0, 2 pi)
    if w == 0.0:  # a is an odd multiple of pi: +pi, not -pi
        w = TWO_PI
    return w - math.pi


def heading_change(a: float, b: float) -> float:
    """|Rotation| from heading a to heading b, both in [-pi, pi] (as atan2 gives them).

    abs(wrap_angle(b - a)) up to rounding; this one rounds once (2 pi - d is exact for
    d > pi). The leg searches rank equal-length lattice paths by it, so it keeps its
    own arithmetic rather than wrap_angle's.
    """
    d = abs(b - a)
    return TWO_PI - d if d > math.pi else d


def turning_angle(dh: _Angle) -> _Angle:
    """A path's turning angle (heading after minus heading before) wrapped to [-pi, pi).

    wrap_angle but for an exact U-turn, which this puts at -pi: planner.metrics' f4 and
    curvature have used that side since the paper tables, and wrap_angle's +pi would
    change f4 of every path that doubles back. Works on arrays too.
    """
    return (dh + math.pi) % TWO_PI - math.pi


def trapezoid(length: float, v0: float, vmax: float, accel: float,
              decel: float) -> tuple[float, float, float, float, float, float]:
    """(peak, decel, t_acc, t_cruise, t_dec, duration) of a straight run of `length` from
    speed `v0` (<= vmax) to rest.

    Accelerate to `peak` (vmax, or less on a short run: a triangle), cruise, brake at
    `decel`, or harder when v0 cannot stop within `length`. With v0 = 0 this is the
    rest-to-rest run the schedule and the leg tables time.
    """
    if length <= 0.0:
        return 0.0, decel, 0.0, 0.0, 0.0, 0.0
    if v0 > 0.0 and v0 * v0 / (2 * decel) >= length:
        hard = v0 * v0 / (2 * length)
        return v0, hard, 0.0, 0.0, v0 / hard, v0 / hard
    ramp = (vmax * vmax - v0 * v0) / (2 * accel) + vmax * vmax / (2 * decel)
    if length >= ramp:
        peak, t_cruise = vmax, (length - ramp) / vmax
    else:
        # Triangle: peak speed where the accel and decel distances fill the run.
        peak = math.sqrt((2 * length * accel * decel + decel * v0 * v0) / (accel + decel))
        t_cruise = 0.0
    t_acc, t_dec = (peak - v0) / accel, peak / decel
    return peak, decel, t_acc, t_cruise, t_dec, t_acc + t_dec + t_cruise


@dataclass(frozen=True)
class RunProfile:
    """`trapezoid` of one run, with the distance and speed at any time into it."""

    length: float
    v0: float
    accel: float
    decel: float
    peak: float
    t_acc: float
    t_cruise: float
    t_dec: float
    duration: float

    @classmethod
    def build(cls, length: float, v0: float, kin: Kinematics) -> RunProfile:
        length = max(length, 0.0)
        v0 = min(max(v0, 0.0), kin.max_speed) if length > 0.0 else 0.0
        peak, decel, t_acc, t_cruise, t_dec, duration = trapezoid(
            length, v0, kin.max_speed, kin.max_accel, kin.max_decel)
        return cls(length, v0, kin.max_accel, decel, peak, t_acc, t_cruise, t_dec, duration)

    def at(self, t: float) -> tuple[float, float]:
        """(distance covered, speed) `t` seconds after the run starts."""
        if t <= 0.0:
            return 0.0, self.v0
        if t < self.t_acc:
            return self.v0 * t + 0.5 * self.accel * t * t, self.v0 + self.accel * t
        if t < self.t_acc + self.t_cruise:
            s_acc = self.v0 * self.t_acc + 0.5 * self.accel * self.t_acc ** 2
            return s_acc + self.peak * (t - self.t_acc), self.peak
        rest = self.duration - t
        if rest <= 0.0:
            return self.length, 0.0
        return self.length - 0.5 * self.decel * rest * rest, self.decel * rest


def braking_distance(v: float, kin: Kinematics) -> float:
    """Metres a robot at speed `v` needs to stop at max_decel."""
    return v * v / (2 * kin.max_decel)


def stop_penalty(kin: Kinematics) -> float:
    """Seconds a rest-to-rest run loses against cruising at max speed: v/(2a) + v/(2d)
    (the leg searches' price of a stop: `run_time` is never above L/v + this)."""
    v = kin.max_speed
    return v / (2 * kin.max_accel) + v / (2 * kin.max_decel)


def rotation_time(dtheta: float, kin: Kinematics) -> float:
    """Seconds to turn in place by `dtheta` (shortest direction)."""
    return abs(wrap_angle(dtheta)) / kin.rotation_rate


def run_time(length: float, kin: Kinematics) -> float:
    """Seconds to drive `length` metres from rest to rest (trapezoid, or triangle if short)."""
    return trapezoid(length, 0.0, kin.max_speed, kin.max_accel, kin.max_decel)[5]


def time_at_distance(s: float, length: float, kin: Kinematics) -> float:
    """Seconds after the start of a rest-to-rest run of `length` until distance `s` is covered.

    The inverse of `RunProfile.at` for v0 = 0 (its own arithmetic: waypoint times in
    every plan come from it).
    """
    s = min(max(s, 0.0), length)
    if length <= 0:
        return 0.0
    a, d = kin.max_accel, kin.max_decel
    peak = trapezoid(length, 0.0, kin.max_speed, a, d)[0]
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
    if length <= 0:
        return 0.0, 0.0
    return RunProfile.build(length, 0.0, kin).at(t)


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
        if np.allclose(pts[i], pts[i + 1], REPEAT_RTOL, REPEAT_ATOL):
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
        while j < n - 1 and not np.allclose(pts[j], pts[j + 1], REPEAT_RTOL, REPEAT_ATOL) and \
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
    "HEADING_EPS", "REPEAT_ATOL", "REPEAT_RTOL", "SAME_PLACE", "SAME_POINT", "TWO_PI",
    "RunProfile", "TimedPoint", "braking_distance", "distance_at_time", "heading",
    "heading_change", "rotation_time", "run_time", "stop_penalty", "time_at_distance",
    "time_path", "trapezoid", "turning_angle", "wrap_angle",
]
