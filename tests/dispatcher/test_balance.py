"""Fleet balance: a run spreads many tasks over the fleet, not onto a few robots."""

from __future__ import annotations

import collections

import pytest

from dispatcher.scheduler import (
    BALANCE_SHARE,
    MIN_ROUTE_TASKS,
    OpenTask,
    PlanningRequest,
    RobotView,
    route_cap,
    solve,
)
from planner.api import plan
from planner.errors import ProblemError
from planner.problem import PlanningProblem, RobotStart, TaskRequest
from planner.seq.stop import MaxRuntime
from schemas.config import default_fleet
from schemas.orders import TimeWindow
from schemas.robot import Pose2D
from tests.dispatcher.harness import fast_fleet, warehouse_roadmap


def test_the_route_cap_is_twice_the_fair_share_and_never_below_the_floor() -> None:
    assert BALANCE_SHARE == 2.0
    assert route_cap(1000, 200) == 10
    assert route_cap(7, 1) == 14  # one robot: never binds
    assert route_cap(3, 4) == MIN_ROUTE_TASKS
    assert route_cap(0, 0) == MIN_ROUTE_TASKS


def test_a_planning_problem_bounds_each_route() -> None:
    """Six tasks at one station beside robot a, robot b far off: without a bound robot a
    takes all six (the cheapest plan); with 3 per robot, each robot takes three."""
    rm = warehouse_roadmap(2)
    x, y = rm.station_xy("s01")
    robots = (RobotStart("a", x, y, 0.0), RobotStart("b", *rm.station_xy("s16"), 0.0))
    tasks = tuple(TaskRequest(f"t{i}", "o", "s01", 0.0, 3600.0, 1.0) for i in range(6))
    free = plan(PlanningProblem(rm, robots, tasks), MaxRuntime(0.0), insert_only=True)
    assert [len(free.routes[r].tasks) for r in "ab"] == [6, 0]
    capped = plan(PlanningProblem(rm, robots, tasks, max_tasks_per_robot=3), MaxRuntime(0.0),
                  insert_only=True)
    assert [len(capped.routes[r].tasks) for r in "ab"] == [3, 3] and capped.served == 6
    with pytest.raises(ProblemError, match="max_tasks_per_robot"):
        PlanningProblem(rm, robots, tasks, max_tasks_per_robot=0)


def _thirty_tasks_beside_two_robots(quick: bool) -> collections.Counter[str]:
    cfg = fast_fleet(10)
    rm = warehouse_roadmap(10)
    rc = default_fleet(1).robots[0]
    docks = [rm.station_xy(s) for s in sorted(rm.stations)][:10]
    views = tuple(RobotView(f"r{i}", rc.kinematics, rc.footprint, Pose2D(x=x, y=y))
                  for i, (x, y) in enumerate(docks))
    w = TimeWindow(earliest=0.0, latest=3600.0)
    tasks = tuple(OpenTask(f"o{i}", "t0", ("s01", "s02")[i % 2], w, 1.0) for i in range(30))
    out = solve(PlanningRequest(0.0, views, tasks, cfg.planner, 1.0, quick=quick), rm)
    assert not out.unserved
    return collections.Counter(rid for rid, ro in out.robots.items() for _ in ro.tasks)


def test_many_tasks_near_a_few_robots_go_to_many_robots() -> None:
    """Ten robots, 30 tasks at the two stations beside r0 and r1: no robot takes more than
    route_cap(30, 10) = 6 of them in a full run, so at least five robots serve them, and
    all are served."""
    per_robot = _thirty_tasks_beside_two_robots(quick=False)
    assert sum(per_robot.values()) == 30
    assert max(per_robot.values()) <= route_cap(30, 10) == 6
    assert len(per_robot) >= 5


def test_a_quick_run_inserts_where_cheapest_uncapped() -> None:
    """A quick run is not bounded: capped over its few near robots, a route already
    above their mean could take nothing, and every such task started a full run."""
    per_robot = _thirty_tasks_beside_two_robots(quick=True)
    assert sum(per_robot.values()) == 30
    assert max(per_robot.values()) > route_cap(30, 10)
