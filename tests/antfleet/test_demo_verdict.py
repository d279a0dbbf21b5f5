"""`antfleet demo` fails when the recorded footprints of two robots overlapped."""

from __future__ import annotations

from pathlib import Path

import pytest

from antfleet.cmd_demo import _analyse
from fleetlog.record import RunWriter
from schemas.config import FleetConfig, RobotConfig
from schemas.robot import Pose2D, RobotMode, RobotState
from tests.fleetlog.samples import FLEET, KEYS, small_map
from tests.fleetlog.test_analyze import build_run

T0 = 1_700_000_000_000_000_000


def _two_robots(path: Path, gap_m: float) -> None:
    """r1 still at x=1; r2 still `gap_m` further along x, both for 2 s at 10 Hz."""
    cfg = FleetConfig(fleet=FLEET, robots=[RobotConfig(robot_id="r1", start=Pose2D(x=1, y=1)),
                                           RobotConfig(robot_id="r2", start=Pose2D(x=2, y=1))])
    with open(path, "wb") as fh:
        w = RunWriter(fh, fleet=FLEET, config=cfg)
        w.write_sample(KEYS.map(), small_map().to_bytes(), T0)
        for i in range(21):
            for rid, x in (("r1", 1.0), ("r2", 1.0 + gap_m)):
                st = RobotState(stamp=i * 0.1, robot_id=rid, pose=Pose2D(x=x, y=1.0),
                                speed=0.0, mode=RobotMode.IDLE)
                w.write_sample(KEYS.robot_state(rid), st.to_bytes(), T0 + i * 100_000_000 + 1)
        w.close()


def test_overlapping_footprints_fail_the_demo(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    _two_robots(tmp_path / "run.mcap", 0.1)
    assert _analyse(tmp_path / "run.mcap", tmp_path / "out") is False
    assert "demo: FAILED: the footprints of r1 and r2 overlapped" in capsys.readouterr().out


def test_a_run_whose_robots_kept_apart_passes(tmp_path: Path) -> None:
    build_run(tmp_path / "run.mcap")
    assert _analyse(tmp_path / "run.mcap", tmp_path / "out") is True
    assert (tmp_path / "out" / "plots" / "trajectories.png").exists()
    assert (tmp_path / "out" / "csv" / "robots.csv").exists()
