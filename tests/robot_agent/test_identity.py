"""Agents take a peer's identity from the key, not from what the payload claims."""

from __future__ import annotations

from robot_agent.core import AgentCore
from schemas.config import FleetConfig, RobotConfig
from schemas.robot import Pose2D, RobotMode, RobotState


def _core() -> AgentCore:
    cfg = FleetConfig(fleet="t", robots=[RobotConfig(robot_id=r, start=Pose2D(x=0, y=0))
                                         for r in ("r1", "r2", "r3")])
    return AgentCore(cfg, "r1", Pose2D(x=0.0, y=0.0), 0.0, future_stamp=2.5)


def _state(rid: str, stamp: float = 0.1) -> bytes:
    return RobotState(stamp=stamp, robot_id=rid, pose=Pose2D(x=5.0, y=5.0), speed=0.0,
                      mode=RobotMode.IDLE).to_bytes()


def test_a_state_claiming_another_robots_id_is_ignored() -> None:
    """r3 publishing robot_id 'r2' on its own key must not shadow r2 (or blind r1 to it)."""
    core = _core()
    core.on_peer_state(_state("r2"), sender="r3")
    assert "r2" not in core.peers and "r3" not in core.peers
    core.on_peer_state(_state("r2"), sender="r2")
    assert core.peers["r2"].state is not None


def test_a_peer_stamp_too_far_ahead_is_refused_in_wall_terms() -> None:
    """The limit given (fleet s = 0.5 s wall x speed) holds whatever the speed factor."""
    core = _core()
    core.on_peer_state(_state("r2", stamp=3.0), sender="r2")  # 2.9 s ahead of t=0.1 > 2.5
    assert "r2" not in core.peers
    core.on_peer_state(_state("r2", stamp=2.0), sender="r2")
    assert core.peers["r2"].state is not None
