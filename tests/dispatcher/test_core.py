"""The core's order/task state machine and its replanning triggers, driven event by event."""

from __future__ import annotations

from dispatcher.core import (
    IMPROVE_AFTER_WALL_S,
    OrderSubmitted,
    PlanFailed,
    RobotAppeared,
    RobotLost,
    RobotStateReceived,
)
from dispatcher.scheduler import QUICK_LIMIT_S
from schemas.orders import OrderState, TaskState
from schemas.robot import EventKind, Pose2D, RobotMode, RobotState
from tests.dispatcher.harness import Harness, fast_fleet, order


def _planned(n_robots: int = 2, *tasks: tuple[str, float, float], service: float = 1.0
             ) -> Harness:
    h = Harness.make(fast_fleet(n_robots))
    h.all_alive()
    h.submit(order("o1", *(tasks or (("s01", 0, 300),)), service=service))
    h.tick(0.2)
    return h


def _held_planning() -> Harness:
    """Two live robots; planning runs wait in `h.pending` until the test runs them."""
    h = Harness.make(fast_fleet(2))
    h.all_alive()
    h.inline_planning = False
    return h


def _task_robot(h: Harness, task_id: str = "t0") -> str:
    rid = next(t.robot_id for t in h.last_status("o1").tasks if t.task_id == task_id)
    assert rid is not None
    return rid


def test_accepted_then_planned() -> None:
    """An order is planned; it goes accepted -> planned."""
    h = _planned()
    assert h.states_of("o1") == ["accepted", "planned"]
    rid = _task_robot(h)
    plan = h.last_plan(rid)
    assert [t.task_id for t in plan.tasks] == ["t0"]
    t = h.last_status("o1").tasks[0]
    assert t.state == TaskState.ASSIGNED and t.eta is not None
    # Plan semantics: the task waypoint is followed by its hold.
    k = plan.tasks[0].waypoint_index
    assert plan.waypoints[k + 1].t - plan.waypoints[k].t >= 1.0 - 1e-9


def test_nothing_is_planned_without_live_robots() -> None:
    """Orders wait as accepted until a robot is alive, then get planned."""
    h = Harness.make(fast_fleet(2))
    h.submit(order("o1", ("s01", 0, 300)))
    h.tick(0.2)
    assert h.plans == [] and h.last_status("o1").state == OrderState.ACCEPTED
    h.feed(RobotAppeared(h.now, "r2"))
    h.tick(0.2)
    assert h.last_status("o1").state == OrderState.PLANNED and h.last_plan("r2").tasks


def test_in_progress_then_completed() -> None:
    """Arrived -> in service -> done, inside the window: in_progress, then completed."""
    h = _planned()
    rid = _task_robot(h)
    h.now = 20.0
    h.event(rid, EventKind.TASK_ARRIVED, "o1", "t0")
    assert h.last_status("o1").state == OrderState.IN_PROGRESS
    assert h.last_status("o1").tasks[0].state == TaskState.ARRIVED
    h.event(rid, EventKind.TASK_STARTED, "o1", "t0")
    assert h.last_status("o1").tasks[0].state == TaskState.IN_SERVICE
    h.now = 21.0
    h.event(rid, EventKind.TASK_DONE, "o1", "t0")
    st = h.last_status("o1")
    assert st.state == OrderState.COMPLETED and st.tasks[0].done_at == 21.0
    assert h.states_of("o1") == ["accepted", "planned", "in_progress", "completed"]


def test_done_after_the_window_is_late() -> None:
    """A task served after its latest makes the order late."""
    h = _planned(2, ("s01", 0, 30))
    rid = _task_robot(h)
    h.now = 45.0
    h.event(rid, EventKind.TASK_ARRIVED, "o1", "t0")
    h.event(rid, EventKind.TASK_DONE, "o1", "t0")
    st = h.last_status("o1")
    assert st.state == OrderState.LATE and st.tasks[0].state == TaskState.LATE


def test_task_never_reached_fails_the_order() -> None:
    """A task nobody can serve before its window closes becomes unserved; the order fails."""
    h = Harness.make(fast_fleet(2))
    h.submit(order("o1", ("s01", 0, 30)))
    h.tick(31.0)  # no robot alive: nothing planned, then the window passes
    st = h.last_status("o1")
    assert st.state == OrderState.FAILED and st.tasks[0].state == TaskState.UNSERVED


def test_cancel_drops_the_task_from_the_plan() -> None:
    """Cancelling a planned order publishes a new plan without its task."""
    from dispatcher.core import CancelRequested
    from schemas.orders import CancelRequest

    h = _planned()
    rid = _task_robot(h)
    rev = h.last_plan(rid).revision
    h._q += 1
    h.feed(CancelRequested(h.now, h._q, CancelRequest(order_id="o1").to_bytes()))
    h.tick(0.2)
    plan = h.last_plan(rid)
    assert plan.revision > rev and plan.tasks == []
    assert h.last_status("o1").state == OrderState.CANCELLED


def test_done_twice_is_counted_once() -> None:
    """A second task_done (a cached plan served again) changes nothing."""
    h = _planned()
    rid = _task_robot(h)
    h.event(rid, EventKind.TASK_DONE, "o1", "t0")
    n = len(h.statuses)
    h.event(rid, EventKind.TASK_DONE, "o1", "t0")
    assert len(h.statuses) == n


def test_done_is_inferred_from_state_when_the_event_is_lost() -> None:
    """A state past a task's hold marks it done even without its task_done event."""
    h = _planned()
    rid = _task_robot(h)
    plan = h.last_plan(rid)
    k = plan.tasks[0].waypoint_index
    wp = plan.waypoints[k + 1]
    h.now = wp.t + 0.1
    h.state(rid, wp.x, wp.y, revision=plan.revision, index=k + 1)
    assert h.last_status("o1").state == OrderState.COMPLETED


def test_replan_request_gives_a_new_revision() -> None:
    """An agent's replan request leads to a higher revision for that robot."""
    h = _planned()
    rid = _task_robot(h)
    rev = h.last_plan(rid).revision
    h.event(rid, EventKind.REPLAN_REQUESTED, revision=rev)
    h.tick(0.2)
    assert h.last_plan(rid).revision > rev


def test_conflict_report_gives_new_revisions() -> None:
    """A conflict report replans the robot that sent it."""
    h = _planned()
    rid = _task_robot(h)
    rev = h.last_plan(rid).revision
    h.event(rid, EventKind.CONFLICT_DETECTED, revision=rev)
    h.tick(0.2)
    assert h.last_plan(rid).revision > rev


def test_rejected_plan_is_replaced() -> None:
    """A plan the agent refused is followed by a new one."""
    h = _planned()
    rid = _task_robot(h)
    rev = h.last_plan(rid).revision
    h.event(rid, EventKind.PLAN_REJECTED, revision=rev)
    h.tick(0.2)
    assert h.last_plan(rid).revision > rev


def test_robot_behind_its_plan_is_replanned() -> None:
    """A robot that has not reached a waypoint long after its time gets a new plan."""
    h = _planned()
    rid = _task_robot(h)
    plan = h.last_plan(rid)
    w0 = plan.waypoints[0]
    h.now = plan.waypoints[1].t + 10.0  # stuck at the start well past behind_threshold_s
    h.state(rid, w0.x, w0.y, revision=plan.revision, index=0, mode=RobotMode.BLOCKED)
    h.tick(0.2)
    new = h.last_plan(rid)
    assert new.revision > plan.revision
    assert new.tasks and new.tasks[0].task_id == "t0"


def test_lost_robot_tasks_go_to_another_robot() -> None:
    """When a robot's liveliness goes, its unfinished task is planned on the other robot
    once the robot has stayed away for `suspect_s`."""
    h = _planned(2, ("s01", 0, 300))
    rid = _task_robot(h)
    other = "r2" if rid == "r1" else "r1"
    h.event(rid, EventKind.TASK_ARRIVED, "o1", "t0")
    h.feed(RobotLost(h.now, rid))
    assert h.last_status("o1").tasks[0].state == TaskState.ARRIVED  # suspect: kept
    h.tick(h.core.config.dispatcher.suspect_s)  # gone: back to the pool, then replanned
    assert TaskState.PENDING in {t.tasks[0].state for t in h.statuses}
    assert h.last_plan(rid).tasks == []  # the cache holds no task for a restarted agent
    h.tick(0.2)
    assert [t.task_id for t in h.last_plan(other).tasks] == ["t0"]
    assert _task_robot(h) == other


def test_revisions_always_increase() -> None:
    """Every plan sent has a higher revision than the one before, whichever the robot."""
    h = _planned(2, ("s01", 0, 300), ("s16", 0, 300))
    for rid in ("r1", "r2"):
        h.event(rid, EventKind.REPLAN_REQUESTED)
    h.tick(0.2)
    revs = [p.revision for p in h.plans]
    assert revs == sorted(revs) and len(set(revs)) == len(revs) >= 3


def test_planner_failure_is_retried() -> None:
    """A failed planning run leaves the core dirty so the next tick tries again."""
    h = _held_planning()
    h.submit(order("o1", ("s01", 0, 300)))
    assert h.pending and h.core.planning
    h.pending.clear()
    h.feed(PlanFailed(h.now, "boom"))
    assert not h.core.planning and h.core.dirty
    h.inline_planning = True
    h.tick(0.2)
    assert h.last_status("o1").state == OrderState.PLANNED


def test_an_order_is_planned_at_once_when_the_planner_is_idle() -> None:
    """No tick needed: accepting an order starts a planning run straight away."""
    h = _held_planning()
    h.submit(order("o1", ("s01", 0, 300)))
    assert len(h.pending) == 1 and h.core.planning
    assert [t.task_id for t in h.pending[0].request.tasks] == ["t0"]


def test_an_order_is_placed_by_a_quick_run_then_improved_by_a_full_one() -> None:
    """Insertion first: the run a new order starts is quick; once orders pause for
    IMPROVE_AFTER_WALL_S a full run (the ACO's whole budget) improves on it; then nothing."""
    h = _held_planning()
    h.submit(order("o1", ("s01", 0, 300)))
    first = h.pending[0].request
    assert first.quick and first.time_limit == QUICK_LIMIT_S < first.planner.aco.time_limit_s
    h.run_planning()
    assert h.last_status("o1").state == OrderState.PLANNED
    h.tick(0.2)
    assert h.pending == []  # still within the pause it waits for
    h.tick(IMPROVE_AFTER_WALL_S * h.core.clock.speed)
    assert len(h.pending) == 1 and not h.pending[0].request.quick
    assert h.pending[0].request.time_limit == first.planner.aco.time_limit_s
    h.run_planning()
    h.tick(1.0)
    assert h.pending == []


def test_a_robot_asking_for_a_plan_does_not_wait_for_the_pause() -> None:
    """The improvement waits for a pause in the orders; a replan request does not."""
    h = _held_planning()
    h.submit(order("o1", ("s01", 0, 300)))
    h.run_planning()
    rid = _task_robot(h)
    h.event(rid, EventKind.REPLAN_REQUESTED)
    h.tick(0.2)
    assert len(h.pending) == 1


def test_a_lost_robots_tasks_are_placed_by_a_quick_run() -> None:
    """A robot gone past its suspect bound: its tasks wait, so the run that moves them is
    quick, like a new order's."""
    h = _held_planning()
    h.submit(order("o1", ("s01", 0, 300)))
    h.run_planning()
    h.tick(0.2)
    h.run_planning()
    rid = _task_robot(h)
    h.feed(RobotLost(h.now, rid))
    h.tick(h.core.config.dispatcher.suspect_s)
    assert len(h.pending) == 1 and h.pending[0].request.quick
    assert [t.task_id for t in h.pending[0].request.tasks] == ["t0"]


def test_orders_during_a_run_are_planned_when_it_ends() -> None:
    """Orders accepted while a run is under way start the next run on its result."""
    h = _held_planning()
    h.submit(order("o1", ("s01", 0, 300)))
    h.submit(order("o2", ("s02", 0, 300)))
    h.submit(order("o3", ("s03", 0, 300)))
    assert len(h.pending) == 1  # one run at a time; o2 and o3 wait for it
    h.run_planning()  # o1's run ends -> o2 and o3 planned together, no tick in between
    assert h.pending == [] and not h.core.planning
    assert {h.last_status(o).state for o in ("o1", "o2", "o3")} == {OrderState.PLANNED}


def test_an_order_during_a_run_hurries_it_once() -> None:
    """The running run is asked to return early, once, however many orders arrive."""
    from dispatcher.core import HurryPlanning, commands_of

    h = _held_planning()
    first = h.feed(OrderSubmitted(h.now, 1, order("o1", ("s01", 0, 300)).to_bytes()))
    assert commands_of(HurryPlanning, first) == []  # idle planner: planned at once instead
    second = h.feed(OrderSubmitted(h.now, 2, order("o2", ("s02", 0, 300)).to_bytes()))
    third = h.feed(OrderSubmitted(h.now, 3, order("o3", ("s03", 0, 300)).to_bytes()))
    assert len(commands_of(HurryPlanning, second)) == 1
    assert commands_of(HurryPlanning, third) == []
    h.run_planning()
    assert {h.last_status(o).state for o in ("o1", "o2", "o3")} == {OrderState.PLANNED}


def test_robot_triggers_still_wait_for_the_tick() -> None:
    """A replan request (not an order) is batched into the next tick's run."""
    h = _planned()
    rid = _task_robot(h)
    h.inline_planning = False
    h.event(rid, EventKind.REPLAN_REQUESTED)
    assert h.pending == [] and h.core.dirty
    h.tick(0.2)
    assert len(h.pending) == 1


def test_fleet_status_on_tick() -> None:
    """Ticks publish fleet status with robots, clock and orders by state."""
    h = _planned()
    fs = h.fleet[-1]
    assert {r.robot_id for r in fs.robots} == {"r1", "r2"}
    assert all(r.alive for r in fs.robots)
    h.tick(2.0)
    assert h.fleet[-1].orders_by_state == {"planned": 1}


def test_plans_end_back_at_home() -> None:
    """After its last task a robot drives back to its start, clearing the station."""
    h = _planned()
    rid = _task_robot(h)
    plan = h.last_plan(rid)
    home = h.core.robots[rid].start
    last = plan.waypoints[-1]
    assert (last.x, last.y) == (home.x, home.y)
    k = plan.tasks[0].waypoint_index
    assert plan.waypoints[k].x != home.x or plan.waypoints[k].y != home.y


def test_a_state_from_the_future_is_refused_and_does_not_shadow_real_ones() -> None:
    """A forged state stamped far ahead is counted bad; the robot's real reports still count."""
    h = _planned()
    rid = _task_robot(h)
    core = h.core
    before = core.stats["bad_states"]
    forged = RobotState(stamp=1e9, robot_id=rid, pose=Pose2D(x=1.0, y=1.0), speed=0.0,
                        mode=RobotMode.IDLE)
    h.feed(RobotStateReceived(h.now, rid, forged.to_bytes()))
    assert core.stats["bad_states"] == before + 1
    h.state(rid, 3.0, 4.0)
    track = core.robots[rid]
    assert track.state is not None and track.state.pose.x == 3.0
