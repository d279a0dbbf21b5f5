"""planner.motion is the one motion model: the leg tables' compiled copy and the agent use it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner import legs
from planner.metrics import corner_list, path_metrics
from planner.motion import (
    CurveProfile,
    RunProfile,
    curve_speed,
    heading_change,
    move_point,
    move_shape,
    run_time,
    time_path,
    trapezoid,
    turning_angle,
    wrap_angle,
)
from schemas.config import Kinematics

KINS = (Kinematics(), Kinematics(max_speed=1.5, max_accel=0.7, max_decel=1.3))
ANGLES = np.concatenate([np.linspace(-10.0, 10.0, 4001), [math.pi, -math.pi, 3 * math.pi, 0.0]])


def test_wrap_angle_lands_in_minus_pi_to_pi() -> None:
    """wrap_angle gives (-pi, pi]: an odd multiple of pi is +pi."""
    w = np.asarray([wrap_angle(float(a)) for a in ANGLES])
    assert np.all((w > -math.pi) & (w <= math.pi))
    assert wrap_angle(-math.pi) == math.pi and wrap_angle(3 * math.pi) == math.pi


def test_turning_angle_is_wrap_angle_but_for_a_u_turn() -> None:
    """The metrics' turning angle puts an exact U-turn at -pi and agrees elsewhere."""
    assert turning_angle(math.pi) == -math.pi
    rest = [float(a) for a in ANGLES if (a + math.pi) % (2 * math.pi) != 0.0]
    assert all(turning_angle(a) == wrap_angle(a) for a in rest)


def test_compiled_copies_are_the_python_model_bit_for_bit() -> None:
    """planner.legs' numba twins compute exactly what planner.motion does.

    numba's cache keys on the caller's file, so after editing planner/motion.py a stale
    compiled copy would fail here (touch planner/legs.py to recompile)."""
    h = [math.atan2(math.sin(a), math.cos(a)) for a in ANGLES]
    for a in ANGLES:
        assert legs._wrap_angle(float(a)) == wrap_angle(float(a))
        assert legs._turning_angle(float(a)) == turning_angle(float(a))
    for a, b in zip(h[:-1], h[1:], strict=True):
        assert legs._heading_change(a, b) == heading_change(a, b)
    for kin in KINS:
        for length in np.linspace(0.0, 4.0, 81):
            args = (float(length), 0.0, kin.max_speed, kin.max_accel, kin.max_decel)
            assert legs._trapezoid(*args) == trapezoid(*args)


@pytest.mark.parametrize("kin", KINS)
def test_agent_run_from_rest_takes_the_scheduled_time_exactly(kin: Kinematics) -> None:
    """The agent's profile from rest ends at run_time to the last bit (one formula)."""
    for length in np.linspace(0.0, 6.0, 121):
        prof = RunProfile.build(float(length), 0.0, kin)
        assert prof.duration == run_time(float(length), kin)
        assert prof.at(prof.duration) == (prof.length, 0.0)


@pytest.mark.parametrize("v0", [0.2, 0.8, 1.0])
def test_run_from_speed_reaches_its_end_at_rest(v0: float) -> None:
    """From speed v0 the profile covers the run and stops, braking harder when it must."""
    kin = KINS[0]
    for length in (0.05, 0.3, 1.0, 5.0):
        prof = RunProfile.build(length, v0, kin)
        s, v = prof.at(prof.duration - 1e-9)
        assert s == pytest.approx(length, abs=1e-6) and v == pytest.approx(0.0, abs=1e-6)
        assert prof.at(0.0) == (0.0, v0)
        assert prof.decel >= kin.max_decel


# ---- curves (issue 20 stage 2) ------------------------------------------------------------


def _curve_kin() -> Kinematics:
    return Kinematics(max_speed=1.2, max_accel=0.8, max_decel=1.1, max_lateral_accel=0.9)


def test_a_one_piece_curve_profile_is_the_trapezoid() -> None:
    """A straight run as one uncapped piece from rest: CurveProfile times it as trapezoid
    does (the same physics, its own arithmetic)."""
    for kin in KINS:
        for length in (0.05, 0.4, 1.0, 3.7):
            prof = CurveProfile.build([length], [kin.max_speed], 0.0, kin)
            assert prof.duration == pytest.approx(run_time(length, kin), rel=1e-12)
            for frac in (0.1, 0.5, 0.9):
                t = frac * prof.duration
                s, v = prof.at(t)
                ref = RunProfile.build(length, 0.0, kin).at(t)
                assert (s, v) == pytest.approx(ref, abs=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_curve_profile_keeps_every_limit_and_stops_only_at_the_end(seed: int) -> None:
    """Random pieces and caps: the speed never exceeds a piece's cap, changes no faster
    than the acceleration or deceleration, is positive until the run's end, where it
    is zero; time_at inverts at."""
    kin = _curve_kin()
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 7))
    lengths = rng.uniform(0.05, 2.0, n).tolist()
    caps = rng.uniform(0.2, kin.max_speed, n).tolist()
    v0 = float(rng.uniform(0.0, caps[0]))
    prof = CurveProfile.build(lengths, caps, v0, kin)
    starts = np.concatenate([[0.0], np.cumsum(lengths)])
    ts = np.linspace(0.0, prof.duration, 2001)
    sv = np.asarray([prof.at(float(t)) for t in ts])
    assert sv[0, 0] == 0.0 and sv[0, 1] == pytest.approx(v0)
    assert sv[-1, 0] == pytest.approx(sum(lengths)) and sv[-1, 1] == 0.0
    assert np.all(np.diff(sv[:, 0]) >= -1e-12)
    assert np.all(sv[1:-1, 1] > 0.0)
    dv = np.diff(sv[:, 1]) / np.diff(ts)
    assert dv.max() <= kin.max_accel + 1e-6 and dv.min() >= -kin.max_decel - 1e-6
    for (s, v) in sv:
        q = min(int(np.searchsorted(starts, s, side="right")) - 1, n - 1)
        assert v <= caps[q] + 1e-9
    for t, (s, _) in zip(ts[1:-1:50], sv[1:-1:50], strict=True):
        assert prof.time_at(float(s)) == pytest.approx(float(t), abs=1e-9)


def test_time_path_drives_a_blended_corner_without_stopping() -> None:
    """An L rounded into a quarter circle of radius 0.6: the arc is driven at the yaw-rate
    and lateral-acceleration cap, tangents meet (no turn in place), the run from rest
    to rest is one profile, and the compiled leg timing (planner.legs.curve_time) gives
    the same duration; without curvature time_path is the straight model, unchanged."""
    kin = _curve_kin()
    r = 0.6
    arc = [(2.0 + r * math.sin(a), 1.0 + r - r * math.cos(a))
           for a in np.linspace(0.0, math.pi / 2, 9)]
    xy = np.asarray([(0.0, 1.0), *arc, (2.0 + r, 4.0)])
    kappa = np.zeros(len(xy))
    kappa[2:len(arc) + 1] = 1.0 / r
    timed = time_path(xy, 0.0, 5.0, kin, curvature=kappa)
    assert [p.curvature for p in timed[1:]] == kappa[1:].tolist()
    cap = curve_speed(1.0 / r, kin.max_speed, kin.rotation_rate, kin.max_lateral_accel)
    assert cap == pytest.approx(math.sqrt(kin.max_lateral_accel * r))
    # On the arc the robot holds the cap: its points are passed at speed cap.
    for a, b in zip(timed[2:len(arc)], timed[3:len(arc) + 1], strict=True):
        step = r * (math.pi / 2) / (len(arc) - 1)
        assert (b.t - a.t) == pytest.approx(step / cap, rel=1e-9)
        assert b.theta == pytest.approx(a.theta + step / r, abs=1e-9)
    lengths = [2.0, r * math.pi / 2, 3.0 - r]
    whole = CurveProfile.build(lengths, [kin.max_speed, cap, kin.max_speed], 0.0, kin)
    assert timed[-1].t - 5.0 == pytest.approx(whole.duration, rel=1e-12)
    assert legs.curve_time(xy, kappa, 0.0, kin) == pytest.approx(whole.duration, rel=1e-12)
    straight = time_path(xy[[0, 1, -1]], 0.0, 0.0, kin)
    assert time_path(xy[[0, 1, -1]], 0.0, 0.0, kin, curvature=np.zeros(3)) == straight
    assert whole.duration < straight[-1].t


def test_move_shape_and_point_agree() -> None:
    """An arc's end tangent, length and end point are what move_point gives at its length;
    a straight move is a line."""
    for kappa in (-2.0, -0.3, 0.7, 1.9):
        h0, length = 0.4, 1.1
        bx, by, h1 = move_point(1.0, 2.0, h0, kappa, length)
        g0, g1, glen = move_shape(1.0, 2.0, bx, by, kappa)
        assert (g0, g1, glen) == pytest.approx((h0, h1, length), abs=1e-12)
    assert move_shape(0.0, 0.0, 3.0, 4.0, 0.0) == (math.atan2(4, 3), math.atan2(4, 3), 5.0)


def test_corners_count_a_curve_once_however_it_is_sampled() -> None:
    """A quarter circle sampled by 3 or by 90 points is one corner of pi/2 (f3 1); a
    polyline's corners are its turning vertices, as eq. (3) counts them; f4 is eq. (4)
    over consecutive corners."""
    r = 0.8
    for n in (3, 90):
        a = np.linspace(0.0, math.pi / 2, n)
        arc = np.stack([r * np.sin(a), r - r * np.cos(a)], axis=1)
        xy = np.vstack([[-1.0, 0.0], arc, [r, 2.0]])
        kappa = np.r_[0.0, 0.0, np.full(n - 1, 1.0 / r), 0.0]
        m = path_metrics(xy, math.pi / 8, curvature=kappa)
        assert m.turns == 1 and m.turning_rad == pytest.approx(math.pi / 2)
        assert m.length == pytest.approx(1.0 + r * math.pi / 2 + 2.0 - r)
        assert corner_list(xy, kappa) == pytest.approx([math.pi / 2])
    poly = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [2.0, 1.0], [3.0, 2.0]])
    ref = path_metrics(poly, math.pi / 8)
    m = path_metrics(poly, math.pi / 8, curvature=np.zeros(len(poly)))
    assert (m.turns, m.turning_rad, m.length) == (ref.turns, pytest.approx(ref.turning_rad),
                                                  ref.length)
    assert m.f4 == pytest.approx(abs(-math.pi / 4 - math.pi / 2))  # corners pi/2, -pi/4
    # An S: a left quarter circle straight into a right one is two corners.
    a = np.linspace(0.0, math.pi / 2, 5)[1:]
    left = np.stack([r * np.sin(a), r - r * np.cos(a)], axis=1)
    right = np.stack([r + r - r * np.cos(a), r + r * np.sin(a)], axis=1)
    s_xy = np.vstack([[0.0, 0.0], left, right])
    s_kap = np.r_[0.0, np.full(4, 1.0 / r), np.full(4, -1.0 / r)]
    assert corner_list(s_xy, s_kap) == pytest.approx([math.pi / 2, -math.pi / 2])
