"""planner.motion is the one motion model: the leg tables' compiled copy and the agent use it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner import legs
from planner.motion import (
    RunProfile,
    heading_change,
    run_time,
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
