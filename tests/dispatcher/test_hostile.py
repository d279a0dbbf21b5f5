"""Bounds and codes against hostile or oversized input to the dispatcher (issue 15)."""

from __future__ import annotations

import os
import signal
import threading

from dispatcher.core import Event, PlanReady, RobotEventReceived
from dispatcher.plan_bounds import MAX_SENT_WAYPOINTS, fitted, horizon
from dispatcher.service import ProcessPlanner
from schemas.common import MAX_PAYLOAD_BYTES
from schemas.errors import DecodeError
from schemas.orders import OrderRejected, RejectCode, TaskState
from schemas.robot import EventKind, Plan, PlanTask, RobotEvent, RobotState, Waypoint
from tests.dispatcher.harness import Harness, fast_fleet, order, planned


def _wps(n: int) -> list[Waypoint]:
    return [Waypoint(x=0.1 * (i // 2), y=1.0, theta=0.0, t=float(i)) for i in range(n)]


def _tasks(n: int, every: int) -> list[PlanTask]:
    from schemas.orders import TimeWindow

    return [PlanTask(task_id=f"t{k}", order_id="o", waypoint_index=k * every,
                     window=TimeWindow(earliest=0, latest=1e6)) for k in range(n)]


def test_a_long_plan_is_cut_to_a_horizon_that_fits_a_message() -> None:
    """9,000 waypoints and 300 tasks: the plan sent keeps the first stops with their holds
    and encodes under the agents' payload limit."""
    wps, tasks = _wps(9000), _tasks(300, every=30)
    cut_w, cut_t = horizon(wps, tasks)
    assert len(cut_w) <= MAX_SENT_WAYPOINTS and len(cut_t) <= 200
    assert all(t.waypoint_index + 1 < len(cut_w) for t in cut_t)
    plan = fitted(lambda w, t: Plan(robot_id="r1", plan_id="r1.x", revision=1,
                                    waypoints=list(w), tasks=list(t)), wps, tasks)
    assert len(plan.to_bytes()) <= MAX_PAYLOAD_BYTES
    assert [t.task_id for t in plan.tasks] == [t.task_id for t in tasks[:len(plan.tasks)]]


def test_a_short_plan_is_not_touched() -> None:
    wps, tasks = _wps(40), _tasks(3, every=10)
    assert horizon(wps, tasks) == (tuple(wps), tuple(tasks))


def test_every_parser_error_is_the_packages_own() -> None:
    """Deep nesting, 100 kB of '{', invalid UTF-8, [1e999]: DecodeError, nothing else."""
    for payload in (b"[" * 3000 + b"]" * 3000, b"{" * 100_000, b"\xff\xfe\xfd", b"[1e999]"):
        for model in (RobotState, RobotEvent, Plan):
            try:
                model.from_bytes(payload)
            except DecodeError:
                continue
            raise AssertionError(f"{model.__name__} accepted {payload[:10]!r}")


def test_a_window_shifted_past_the_fleet_time_limit_is_a_coded_rejection() -> None:
    h = Harness.make(fast_fleet(2), now=100.0)
    rej = h.submit(order("far", ("s01", 0, 1e9)))
    assert isinstance(rej, OrderRejected) and rej.code == RejectCode.MALFORMED
    assert "tasks.0.window" in rej.message and "fleet-time limit" in rej.message


def test_open_tasks_are_capped_with_a_clear_code() -> None:
    h = Harness.make(fast_fleet(2, max_open_tasks=3))
    assert not isinstance(h.submit(order("a", ("s01", 0, 900), ("s02", 0, 900))), OrderRejected)
    rej = h.submit(order("b", ("s03", 0, 900), ("s04", 0, 900)))
    assert isinstance(rej, OrderRejected) and rej.code == RejectCode.CAPACITY
    assert "tasks are open" in rej.message


def test_task_events_only_for_the_robots_own_tasks_and_never_stamped_ahead() -> None:
    """A robot reporting another's task is ignored; a stamp from the future is clamped."""
    h, rid, other = planned()
    bad = h.core.stats["bad_events"]
    h.event(other, EventKind.TASK_DONE, "o1", "t0")
    assert h.last_status("o1").tasks[0].state != TaskState.DONE
    assert h.core.stats["bad_events"] == bad + 1
    e = RobotEvent(stamp=h.now + 500.0, robot_id=rid, kind=EventKind.TASK_ARRIVED,
                   order_id="o1", task_id="t0")
    h.feed(RobotEventReceived(h.now, rid, e.to_bytes()))
    assert h.last_status("o1").tasks[0].arrived_at == h.now


def test_a_refusal_without_a_revision_counts_for_the_latest_plan() -> None:
    """An agent that cannot decode a plan (too large) cannot name its revision."""
    h, rid, _ = planned()
    rev = h.last_plan(rid).revision
    h.event(rid, EventKind.PLAN_REJECTED)
    assert rev in h.core.robots[rid].refused


def test_a_killed_planning_worker_is_replaced() -> None:
    """The worker killed (as the OOM killer would): the next run starts a new one."""
    cfg = fast_fleet(2)
    h = Harness.make(cfg)
    h.all_alive()
    h.inline_planning = False
    h.submit(order("o1", ("s01", 0, 300)))
    request = h.pending.pop().request
    robot = cfg.robots[0]
    planner = ProcessPlanner(h.core.roadmap, robot.kinematics, robot.footprint)
    try:
        for pid in list(planner._pool._processes):  # type: ignore[attr-defined]
            os.kill(pid, signal.SIGKILL)
        got: list[Event] = []
        done = threading.Event()
        planner.submit(request, lambda ev: (got.append(ev), done.set()))
        if not done.wait(120):
            raise AssertionError("no planning result")
        if not isinstance(got[0], PlanReady):  # the kill raced the submit: the run failed
            done.clear()
            planner.submit(request, lambda ev: (got.append(ev), done.set()))
            assert done.wait(120)
        assert isinstance(got[-1], PlanReady) and planner.restarts >= 1
    finally:
        planner.close()
