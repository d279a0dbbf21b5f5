"""The agent shell's pure helpers: start pose resolution and the tick period."""

from __future__ import annotations

import pytest

from robot_agent.errors import StartPoseError
from robot_agent.service import FLEET_WALL_HZ, MAX_WALL_HZ, resolve_start, wall_period
from schemas.config import default_fleet


def test_start_from_argument_config_pose_or_station() -> None:
    """--start wins; a station name in the config resolves through the roadmap."""
    cfg = default_fleet(2)
    assert resolve_start(cfg, "r1", "1.5,2,0.25").model_dump() == {"x": 1.5, "y": 2.0,
                                                                    "theta": 0.25}
    assert resolve_start(cfg, "r1", "3,4").theta == 0.0
    dock = resolve_start(cfg, "r1", None)  # "dock1" in the built-in fleet
    assert 0.0 < dock.x < 20.0 and 0.0 < dock.y < 20.0


@pytest.mark.parametrize("bad", ["1", "a,b", "1,2,3,4", "nan,1"])
def test_bad_start_is_named(bad: str) -> None:
    """A malformed --start is refused naming the value."""
    with pytest.raises(StartPoseError, match="--start"):
        resolve_start(default_fleet(1), "r1", bad)


def test_unknown_station_is_named() -> None:
    """A start station the map does not have is refused naming it."""
    cfg = default_fleet(1)
    robot = cfg.robots[0].model_copy(update={"start": "nowhere"})
    cfg = cfg.model_copy(update={"robots": [robot]})
    with pytest.raises(StartPoseError, match="'nowhere'"):
        resolve_start(cfg, "r1", None)


def test_state_period_is_fleet_time_capped_in_wall_time() -> None:
    """10 Hz fleet time: 0.1 wall s at x1, capped at MAX_WALL_HZ when the fleet runs fast."""
    assert wall_period(10.0, 1.0, 20) == pytest.approx(0.1)
    assert wall_period(10.0, 2.0, 20) == pytest.approx(0.05)
    assert wall_period(10.0, 10.0, 20) == pytest.approx(1.0 / MAX_WALL_HZ)
    assert wall_period(10.0, 50.0, 20) * 50.0 == pytest.approx(1.0)
    # A small fleet shares FLEET_WALL_HZ: 4 agents at x10 keep 10 Hz of fleet time,
    # 20 agents get the per-agent floor.
    assert wall_period(10.0, 10.0, 4) == pytest.approx(0.01)
    assert wall_period(10.0, 10.0, 20) == pytest.approx(1.0 / MAX_WALL_HZ)
    assert wall_period(10.0, 20.0, 4) == pytest.approx(4 / FLEET_WALL_HZ)
