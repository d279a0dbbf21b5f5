"""A planning run sees the held tasks and the pending ones due first, not the whole backlog."""

from __future__ import annotations

from dispatcher.core import PlanFailed
from dispatcher.horizon import MIN_TASKS, within_horizon
from dispatcher.orders import TaskRecord
from schemas.orders import OrderState, TimeWindow
from schemas.robot import EventKind
from tests.dispatcher.harness import Harness, fast_fleet, order


def _task(i: int, latest: float, robot: str | None = None, earliest: float = 0.0
          ) -> TaskRecord:
    return TaskRecord(f"o{i}", "t0", "s01", TimeWindow(earliest=earliest, latest=latest),
                      robot_id=robot)


def test_a_small_backlog_is_planned_whole() -> None:
    tasks = [_task(i, 100.0 + i) for i in range(MIN_TASKS)]
    assert within_horizon(tasks, robots=2, per_robot=5)[:2] == (tasks, 0)


def test_held_tasks_always_and_the_pending_ones_due_first() -> None:
    """Cap max(MIN_TASKS, robots x per_robot); held tasks count against it."""
    held = [_task(100 + i, 900.0, robot="r1") for i in range(5)]
    pending = [_task(i, 500.0 - i) for i in range(40)]  # o39 is due first
    chosen, pooled, _ = within_horizon(held + pending, robots=2, per_robot=10)
    assert pooled == 40 - (MIN_TASKS - 5)
    assert held == chosen[:5]
    assert {t.order_id for t in chosen[5:]} == {f"o{i}" for i in range(39, 39 - 15, -1)}


def test_at_equal_windows_the_first_accepted_are_planned_first() -> None:
    """Tasks are given in acceptance order; ids must not decide ("o100" < "o99")."""
    pending = [_task(i, 1800.0) for i in range(95, 125)]  # o95 .. o124, accepted in turn
    chosen, pooled, _ = within_horizon(pending, robots=2, per_robot=10)
    assert pooled == 10
    assert [t.order_id for t in chosen] == [f"o{i}" for i in range(95, 115)]


def test_pooled_tasks_come_in_as_robots_free_up() -> None:
    """25 pending orders, 2 robots, 1 task each (the minimum of 20 rules): runs plan the 20 due
    first and the rest wait, accepted; a finished task makes room, and the next run takes
    the next one due."""
    h = Harness.make(fast_fleet(2, horizon_tasks_per_robot=1))
    h.all_alive()
    h.inline_planning = False  # the backlog arrives before any run ends
    for i in range(25):
        h.submit(order(f"o{i:02d}", ("s01", 0, 1000 - i)))  # o24 is due first
    h.pending.clear()
    h.feed(PlanFailed(h.now, "the first run is dropped"))
    h.inline_planning = True
    h.tick(1.0)
    assert h.core.pooled == 5
    planned = {s.order_id for s in h.statuses if s.state == OrderState.PLANNED}
    assert planned == {f"o{i:02d}" for i in range(5, 25)}
    assert h.last_status("o04").state == OrderState.ACCEPTED  # pooled: accepted, waiting
    done = h.last_status("o24").tasks[0]
    assert done.robot_id is not None
    h.event(done.robot_id, EventKind.TASK_DONE, "o24", "t0")
    h.tick(1.0)
    assert h.last_status("o04").state == OrderState.PLANNED and h.core.pooled == 4


def test_a_task_whose_window_opens_beyond_the_horizon_waits_for_it() -> None:
    """A pending task opening more than `ahead_s` from now is pooled, and the horizon says
    when the first such one comes within it; held tasks are planned whenever they open."""
    soon, later, latest = _task(1, 500.0, earliest=50.0), _task(2, 900.0, earliest=400.0), \
        _task(3, 950.0, earliest=700.0)
    held = _task(4, 990.0, robot="r1", earliest=800.0)
    h = within_horizon([soon, later, latest, held], robots=2, per_robot=10, now=0.0,
                       ahead_s=300.0)
    assert h.chosen == [soon, held] and h.pooled == 2 and h.opens_at == 100.0
    h = within_horizon([soon, later, latest, held], robots=2, per_robot=10, now=100.0,
                       ahead_s=300.0)
    assert h.chosen == [soon, later, held] and h.opens_at == 400.0


def test_an_order_for_later_is_accepted_now_and_planned_when_its_window_nears() -> None:
    """Submitted with its window 200 s out and a 100 s horizon: accepted, not planned
    (no robot drives there to wait); planned at the first tick 100 s before it opens."""
    h = Harness.make(fast_fleet(2, horizon_ahead_s=100.0))
    h.all_alive()
    h.submit(order("o1", ("s01", 200, 400)))
    h.tick(1.0)
    assert h.last_status("o1").state == OrderState.ACCEPTED and h.core.pooled == 1
    assert not any(p.tasks for p in h.plans)
    h.tick(98.0)  # t = 99
    assert h.last_status("o1").state == OrderState.ACCEPTED
    h.tick(1.0)  # t = 100: within the horizon
    h.tick(1.0)
    assert h.last_status("o1").state == OrderState.PLANNED and h.core.pooled == 0
