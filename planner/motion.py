"""Robot motion model shared by the planner, the reservation table and the simulated agent.

A robot drives straight runs with a trapezoidal speed profile from rest to rest
(max speed, acceleration, deceleration) and turns in place at the rotation
rate between runs, so turning is never free (paper f3/f4). The schedule the
dispatcher publishes, the leg tables (planner.legs, compiled) and the agent's
simulation (`RunProfile`, which also starts a run at speed) all come from
`trapezoid` and `wrap_angle` here; the angle and same-place conventions live here too.

Blended plans (issue 20) add arcs: a run then goes on through moves whose tangents
meet, slowing for each arc to what the yaw-rate and lateral-acceleration limits
allow (the curve section below, `CurveProfile` for the agent). Paths without arcs
are timed by the straight model alone, unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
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


# ---- curves (issue 20 stage 2, `[roadmap] smoothing = "blend"`) ------------------------
#
# A move (from one waypoint to the next) is straight or a circular arc of signed
# curvature kappa (left turns positive) that turns less than pi. Moves whose tangents
# meet (within HEADING_EPS) are one run, driven without stopping: speed is capped on
# an arc by the yaw-rate and lateral-acceleration limits (`curve_speed`), and the run's
# profile is the fastest one under those caps, the acceleration and the deceleration
# (`boundary_speeds`, then one `piece_profile` per move). Every function down to
# `curve_schedule` is jitable (plain arithmetic; planner.jitable registers `JITABLE`
# with numba, and planner.legs and planner.blending compile callers), so the leg
# tables, the schedule and the agents share the arithmetic.


def move_shape(ax: float, ay: float, bx: float, by: float,
               kappa: float) -> tuple[float, float, float]:
    """(start tangent, end tangent, length) of the move from a to b with curvature `kappa`
    (0: straight; else the arc through a and b turning less than pi)."""
    dx, dy = bx - ax, by - ay
    c = math.hypot(dx, dy)
    h = math.atan2(dy, dx)
    if kappa == 0.0 or c == 0.0:
        return h, h, c
    half = math.asin(min(abs(kappa) * c / 2.0, 1.0))
    phi = math.copysign(2.0 * half, kappa)
    return wrap_angle(h - phi / 2.0), wrap_angle(h + phi / 2.0), abs(phi / kappa)


def move_point(ax: float, ay: float, h0: float, kappa: float,
               s: float) -> tuple[float, float, float]:
    """(x, y, tangent) `s` metres along the move that leaves (ax, ay) with tangent h0."""
    if kappa == 0.0:
        return ax + s * math.cos(h0), ay + s * math.sin(h0), h0
    h = h0 + kappa * s
    return (ax + (math.sin(h) - math.sin(h0)) / kappa,
            ay - (math.cos(h) - math.cos(h0)) / kappa, wrap_angle(h))


def curve_speed(kappa: float, vmax: float, rate: float, lateral: float) -> float:
    """The speed cap on a move of curvature `kappa`: v |kappa| <= rate (yaw) and
    v^2 |kappa| <= lateral (lateral acceleration)."""
    k = abs(kappa)
    if k == 0.0:
        return vmax
    return min(vmax, rate / k, math.sqrt(lateral / k))


def boundary_speeds(lengths: np.ndarray, caps: np.ndarray, n: int, v0: float, accel: float,
                    decel: float, out: np.ndarray) -> None:
    """Speeds at the n + 1 ends of a run's n pieces into `out`: v0 at the start, rest at the
    end, in between the most both neighbours' caps and the reachable speeds allow (a
    forward pass at `accel`, a backward one at `decel`). v0 itself is kept."""
    out[0] = v0
    for i in range(1, n):
        out[i] = min(caps[i - 1], caps[i])
    out[n] = 0.0
    for i in range(n - 1):
        out[i + 1] = min(out[i + 1], math.sqrt(out[i] * out[i] + 2.0 * accel * lengths[i]))
    for i in range(n - 1, 0, -1):
        out[i] = min(out[i], math.sqrt(out[i + 1] * out[i + 1] + 2.0 * decel * lengths[i]))


def piece_profile(length: float, v_in: float, v_out: float, cap: float, accel: float,
                  decel: float) -> tuple[float, float, float, float, float]:
    """(peak, decel used, t_acc, t_cruise, t_dec) of one piece from v_in to v_out under
    `cap`: `trapezoid` with an end speed. Braking harder than `decel` only when v_in
    cannot come down to v_out within the piece (a robot that must stop sooner)."""
    if length <= 0.0:
        return v_in, decel, 0.0, 0.0, 0.0
    if v_in * v_in > v_out * v_out + 2.0 * decel * length:
        hard = (v_in * v_in - v_out * v_out) / (2.0 * length)
        return v_in, hard, 0.0, 0.0, (v_in - v_out) / hard
    peak = math.sqrt((2.0 * length * accel * decel + decel * v_in * v_in
                      + accel * v_out * v_out) / (accel + decel))
    peak = max(min(peak, cap), v_in, v_out)
    s_ramps = (peak * peak - v_in * v_in) / (2.0 * accel) + \
        (peak * peak - v_out * v_out) / (2.0 * decel)
    t_cruise = max(length - s_ramps, 0.0) / peak if peak > 0.0 else 0.0
    return peak, decel, (peak - v_in) / accel, t_cruise, (peak - v_out) / decel


def piece_at(tau: float, v_in: float, peak: float, dec: float, accel: float, t_acc: float,
             t_cruise: float, t_dec: float) -> tuple[float, float]:
    """(distance, speed) `tau` seconds into a piece of `piece_profile`."""
    if tau <= 0.0:
        return 0.0, v_in
    s_acc = v_in * t_acc + 0.5 * accel * t_acc * t_acc
    if tau < t_acc:
        return v_in * tau + 0.5 * accel * tau * tau, v_in + accel * tau
    if tau < t_acc + t_cruise:
        return s_acc + peak * (tau - t_acc), peak
    d = min(tau - t_acc - t_cruise, t_dec)
    return s_acc + peak * t_cruise + peak * d - 0.5 * dec * d * d, max(peak - dec * d, 0.0)


def piece_time_at(s: float, v_in: float, peak: float, dec: float, accel: float, t_acc: float,
                  t_cruise: float, t_dec: float) -> float:
    """Seconds into a piece of `piece_profile` until `s` metres are covered (`piece_at`'s
    inverse)."""
    if s <= 0.0:
        return 0.0
    s_acc = v_in * t_acc + 0.5 * accel * t_acc * t_acc
    if s <= s_acc:
        if v_in <= 0.0:
            return math.sqrt(2.0 * s / accel)
        return (math.sqrt(v_in * v_in + 2.0 * accel * s) - v_in) / accel
    s_cruise = s_acc + peak * t_cruise
    if s <= s_cruise:
        return t_acc + (s - s_acc) / peak
    r = s - s_cruise
    return t_acc + t_cruise + min((peak - math.sqrt(max(peak * peak - 2.0 * dec * r, 0.0)))
                                  / dec, t_dec)


def curve_schedule(xy: np.ndarray, kappa: np.ndarray, theta0: float, vmax: float,
                   accel: float, decel: float, rate: float, lateral: float, eps: float,
                   t_out: np.ndarray, h_out: np.ndarray) -> None:
    """Time from the start (`t_out`) and heading on arrival (`h_out`) of every point of a
    path whose move into point k has curvature kappa[k]: at rest at point 0 facing
    theta0, turn in place where tangents do not meet, drive each run from rest to rest
    under its caps. A repeated point (a hold) costs nothing here: `time_path` adds waits."""
    n = xy.shape[0]
    t, theta = 0.0, theta0
    t_out[0], h_out[0] = 0.0, theta0
    lengths = np.empty(max(n - 1, 1))
    caps = np.empty(max(n - 1, 1))
    speeds = np.empty(max(n, 2))
    i = 0
    while i < n - 1:
        dx, dy = xy[i + 1, 0] - xy[i, 0], xy[i + 1, 1] - xy[i, 1]
        if abs(dx) <= REPEAT_ATOL + REPEAT_RTOL * abs(xy[i + 1, 0]) and \
                abs(dy) <= REPEAT_ATOL + REPEAT_RTOL * abs(xy[i + 1, 1]):
            t_out[i + 1], h_out[i + 1] = t, theta
            i += 1
            continue
        h0, h1, length = move_shape(xy[i, 0], xy[i, 1], xy[i + 1, 0], xy[i + 1, 1], kappa[i + 1])
        t += abs(wrap_angle(h0 - theta)) / rate
        lengths[0], caps[0] = length, curve_speed(kappa[i + 1], vmax, rate, lateral)
        h_out[i + 1] = h1
        m, j = 1, i + 1
        while j < n - 1:
            g0, g1, lj = move_shape(xy[j, 0], xy[j, 1], xy[j + 1, 0], xy[j + 1, 1], kappa[j + 1])
            if lj <= SAME_POINT or abs(wrap_angle(g0 - h_out[j])) >= eps:
                break
            lengths[m], caps[m] = lj, curve_speed(kappa[j + 1], vmax, rate, lateral)
            h_out[j + 1] = g1
            m += 1
            j += 1
        boundary_speeds(lengths, caps, m, 0.0, accel, decel, speeds)
        for q in range(m):
            peak, dec, ta, tc, td = piece_profile(lengths[q], speeds[q], speeds[q + 1], caps[q],
                                                  accel, decel)
            t += ta + tc + td
            t_out[i + 1 + q] = t
        theta = h_out[j]
        i = j


JITABLE = (wrap_angle, move_shape, move_point, curve_speed, boundary_speeds, piece_profile,
           piece_at, piece_time_at, curve_schedule)
"""What numba must know as jitable before it compiles a caller of these (planner.jitable)."""


@dataclass(frozen=True)
class CurveProfile:
    """The speed profile along a run of pieces (lengths, caps), from speed v0 to rest: what
    the agent drives a curved run with, `RunProfile`'s interface."""

    length: float
    v0: float
    accel: float
    pieces: tuple[tuple[float, float, float, float, float, float, float, float], ...]
    """Per piece: (start s, start t, v_in, peak, decel, t_acc, t_cruise, t_dec)."""
    duration: float

    @classmethod
    def build(cls, lengths: Sequence[float], caps: Sequence[float], v0: float,
              kin: Kinematics) -> CurveProfile:
        n = len(lengths)
        v0 = min(max(v0, 0.0), caps[0]) if n else 0.0
        speeds = np.empty(n + 1)
        boundary_speeds(np.asarray(lengths, float), np.asarray(caps, float), n, v0,
                        kin.max_accel, kin.max_decel, speeds)
        out = []
        s = t = 0.0
        for q in range(n):
            prof = piece_profile(lengths[q], float(speeds[q]), float(speeds[q + 1]), caps[q],
                                 kin.max_accel, kin.max_decel)
            out.append((s, t, float(speeds[q]), *prof))
            s += lengths[q]
            t += prof[2] + prof[3] + prof[4]
        return cls(float(sum(lengths)), v0, kin.max_accel, tuple(out), t)

    def _piece(self, key: int, value: float) -> int:
        q = 0
        while q + 1 < len(self.pieces) and self.pieces[q + 1][key] <= value:
            q += 1
        return q

    def at(self, t: float) -> tuple[float, float]:
        """(distance covered, speed) `t` seconds after the run starts."""
        if t <= 0.0 or not self.pieces:
            return 0.0, self.v0
        if t >= self.duration:
            return self.length, 0.0
        s0, t0, v_in, peak, dec, ta, tc, td = self.pieces[self._piece(1, t)]
        s, v = piece_at(t - t0, v_in, peak, dec, self.accel, ta, tc, td)
        return s0 + s, v

    def time_at(self, s: float) -> float:
        """Seconds after the start until `s` metres are covered."""
        if s <= 0.0 or not self.pieces:
            return 0.0
        if s >= self.length:
            return self.duration
        s0, t0, v_in, peak, dec, ta, tc, td = self.pieces[self._piece(0, s)]
        return t0 + piece_time_at(s - s0, v_in, peak, dec, self.accel, ta, tc, td)


@dataclass(frozen=True)
class TimedPoint:
    """A pose with the fleet time the robot is planned to be there."""

    x: float
    y: float
    theta: float
    t: float
    reverse: bool = False
    """Reached rear first: the body faces `theta`, opposite to the direction of travel."""
    curvature: float = 0.0
    """Of the move that reaches this point (1/m, left positive; 0: straight): the plan's
    `Waypoint.curvature`."""


def heading(p: np.ndarray, q: np.ndarray) -> float:
    return math.atan2(float(q[1] - p[1]), float(q[0] - p[0]))


def time_path(
    xy: np.ndarray, start_theta: float, start_time: float, kin: Kinematics,
    allow_reverse: bool = False, curvature: np.ndarray | None = None,
) -> list[TimedPoint]:
    """Schedule a polyline: turn in place at each corner, drive each straight run rest to rest.

    Points inside a straight run get the time the trapezoid reaches them, so a
    reservation table sees where the robot really is. The heading of a point is
    the heading the robot has when it arrives there (the first point keeps
    `start_theta`; the robot turns there before leaving). With `allow_reverse`
    a run is driven rear first when that needs less turning (a robot backing
    away from a jam, where it may have no room to turn).

    `curvature[k]`: the move into point k is an arc (`curve_schedule`); runs then go on
    through every point where tangents meet, and the points keep their curvature. All
    zero (or None): the straight model above, unchanged.
    """
    pts = np.asarray(xy, dtype=float)
    if len(pts) == 0:
        return []
    if curvature is not None and np.any(np.asarray(curvature) != 0.0):
        return _time_curved(pts, np.asarray(curvature, dtype=float), start_theta, start_time,
                            kin)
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


def _time_curved(pts: np.ndarray, kappa: np.ndarray, start_theta: float, start_time: float,
                 kin: Kinematics) -> list[TimedPoint]:
    n = len(pts)
    ts, hs = np.empty(n), np.empty(n)
    curve_schedule(pts, kappa, start_theta, kin.max_speed, kin.max_accel, kin.max_decel,
                   kin.rotation_rate, kin.max_lateral_accel, HEADING_EPS, ts, hs)
    return [TimedPoint(float(pts[k, 0]), float(pts[k, 1]), float(hs[k]),
                       start_time + float(ts[k]), False, float(kappa[k]) if k else 0.0)
            for k in range(n)]


__all__ = [
    "HEADING_EPS", "JITABLE", "REPEAT_ATOL", "REPEAT_RTOL", "SAME_PLACE", "SAME_POINT", "TWO_PI",
    "CurveProfile", "RunProfile", "TimedPoint", "boundary_speeds", "braking_distance",
    "curve_schedule", "curve_speed", "distance_at_time", "heading", "heading_change",
    "move_point", "move_shape", "piece_at", "piece_profile", "piece_time_at", "rotation_time",
    "run_time", "stop_penalty", "time_at_distance", "time_path", "trapezoid", "turning_angle",
    "wrap_angle",
]
