"""A forged state stamped in the future must not take a robot out of the dispatcher's hands."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from fleetbus import open_session
from schemas.orders import OrderState
from schemas.robot import Pose2D, RobotMode, RobotState
from schemas.transport import SessionSettings
from tests.reliability.harness import KEYS, fleet, order

pytestmark = pytest.mark.e2e


def test_future_stamped_state_is_ignored_and_orders_still_complete(tmp_path: Path) -> None:
    """After a forged state stamped 1e9 s and 3 m off, the next order still completes."""
    with fleet(tmp_path, 1, 10.0) as f:
        st = f.client.submit_and_wait(order("one", "s06"), timeout=40.0)
        assert st.state == OrderState.COMPLETED
        _, real = f.watch.states["r1"]
        forged = RobotState(stamp=1e9, robot_id="r1", speed=0.0, mode=RobotMode.IDLE,
                            pose=Pose2D(x=real.pose.x + 3, y=real.pose.y))
        with open_session(SessionSettings(connect=(f.endpoint,))) as s:
            s.put(KEYS.robot_state("r1"), forged.to_bytes())
        time.sleep(0.5)
        st = f.client.submit_and_wait(order("two", "s16"), timeout=40.0)
        assert st.state == OrderState.COMPLETED, st
