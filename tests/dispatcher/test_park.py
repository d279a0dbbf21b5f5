"""Idle robots wait at their park (`RobotConfig.park`), not wherever they stopped."""

from __future__ import annotations

import math

import pytest

from dispatcher.core import Notice, PlanReady, Tick, commands_of
from dispatcher.scheduler import solve
from dispatcher.service import robot_parks
from planner.errors import RoadmapError
from schemas.config import RobotConfig
from tests.dispatcher.harness import Harness, fast_fleet, warehouse_roadmap


def _parked_fleet() -> Harness:
    cfg = fast_fleet(2)
    robots = [cfg.robots[0].model_copy(update={"park": "s05"}), cfg.robots[1]]
    h = Harness.make(cfg.model_copy(update={"robots": robots}))
    h.all_alive()
    h.tick(0.1)
    return h


def test_an_idle_robot_away_from_its_park_is_sent_there_with_no_task() -> None:
    h = _parked_fleet()
    rm = h.core.roadmap
    px, py = rm.station_xy("s05")
    r1 = h.last_plan("r1")
    end = r1.waypoints[-1]
    assert math.hypot(end.x - px, end.y - py) < 1e-6 and r1.tasks == []
    assert [p for p in h.plans if p.robot_id == "r2"] == [] or \
        len(h.last_plan("r2").waypoints) <= 1  # r2 is at its park already: it stays


def test_a_robot_at_its_park_is_not_sent_again() -> None:
    h = _parked_fleet()
    px, py = h.core.roadmap.station_xy("s05")
    r1 = h.last_plan("r1")
    h.state("r1", px, py, revision=r1.revision, index=len(r1.waypoints) - 1)
    n = len(h.plans)
    h.tick(1.0)
    h.tick(1.0)
    assert [p for p in h.plans[n:] if p.robot_id == "r1"] == []


def test_an_unknown_park_names_the_field() -> None:
    cfg = fast_fleet(2)
    robots = [cfg.robots[0], RobotConfig(robot_id="r2", start="dock2", park="nowhere")]
    with pytest.raises(RoadmapError, match=r"robots\.1\.park: unknown station 'nowhere'"):
        robot_parks(cfg.model_copy(update={"robots": robots}), warehouse_roadmap(2))


def _in_the_way(**dispatcher: float) -> tuple[Harness, list[str]]:
    """r1 sent to its park (dock3) past r2, idle at dock2 on the straight line between;
    the first planning run's result handled. The harness and the notices it gave."""
    cfg = fast_fleet(2)
    robots = [cfg.robots[0].model_copy(update={"park": "dock3"}), cfg.robots[1]]
    disp = cfg.dispatcher.model_copy(update=dispatcher)
    h = Harness.make(cfg.model_copy(update={"robots": robots, "dispatcher": disp}))
    rm = h.core.roadmap
    (x1, y1), (x2, y2), (x3, y3) = (rm.station_xy(f"dock{i}") for i in (1, 2, 3))
    assert abs(y1 - y2) < 1e-6 and abs(y2 - y3) < 1e-6 and x1 < x2 < x3  # one line
    h.all_alive()
    h.state("r1", x1, y1)
    h.state("r2", x2, y2)
    h.inline_planning = False
    h.feed(Tick(h.now + 0.1))
    (start,) = h.pending
    h.pending.clear()
    cmds = h.feed(PlanReady(h.now, solve(start.request, rm)))
    return h, [c.text for c in commands_of(Notice, cmds)]


def test_an_idle_robot_parked_on_anothers_path_moves_aside_at_once() -> None:
    """r1 is sent to its park past r2, which stands idle on the straight line between:
    the reservations find r2 parked in the way, and r2 is sent aside at once (not after
    r1 has been stuck behind it for `deadlock_s`), clear of r1's path, for `yield_s`."""
    h, notes = _in_the_way()
    assert any("r2 is parked in r1's way" in n for n in notes), notes
    assert h.core.stats["made_way"] == 1 and "r2" in h.core.traffic.yielding
    end = h.last_plan("r2").waypoints[-1]
    route = h.last_plan("r1").waypoints
    assert min(math.hypot(end.x - w.x, end.y - w.y) for w in route) >= 0.9


def test_an_idle_robot_is_not_moved_for_a_mover_due_later_than_it_stays_aside() -> None:
    """Moved aside for `yield_s`, it would be back before a mover due later came: it
    stays (a later planning run moves it in time)."""
    h, notes = _in_the_way(yield_s=1.0)
    assert notes == [] and h.core.stats["made_way"] == 0 and "r2" not in h.core.traffic.yielding
