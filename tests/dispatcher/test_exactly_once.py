"""The dispatcher's side of exactly-once: reconcile from states, suspects, hand-over."""

from __future__ import annotations

import dataclasses

from dispatcher.core import PlanReady, RobotAppeared, RobotLost, RobotStateReceived, Tick, _Out
from dispatcher.journal import SaveEvent
from dispatcher.scheduler import PlannedTask, PlanningOutcome, RobotOutcome
from schemas.orders import OrderState, TaskState
from schemas.robot import DoneTask, EventKind, Pose2D, RobotMode, RobotState, Waypoint
from tests.dispatcher.harness import Harness, fast_fleet, order, planned


def _report(h: Harness, rid: str, *done: tuple[str, str, int], incarnation: str = "a1",
            revision: int | None = None, rejected: tuple[str, int] | None = None) -> None:
    st = RobotState(
        stamp=h.now, robot_id=rid, pose=Pose2D(x=1.0, y=1.0), speed=0.0,
        plan_id=h.core.plan_id(rid) if revision is not None else None, revision=revision,
        mode=RobotMode.IDLE, incarnation=incarnation, done_seq=max((d[2] for d in done),
                                                                    default=0),
        done=[DoneTask(order_id=o, task_id=t, seq=q, arrived_at=max(h.now - 2, 0),
                       done_at=h.now) for o, t, q in done],
        rejected_plan_id=rejected[0] if rejected else None,
        rejected_revision=rejected[1] if rejected else None)
    h.feed(RobotStateReceived(h.now, rid, st.to_bytes()))


def test_lost_robot_back_with_the_task_done_completes_it_once() -> None:
    """Plan T to A; A lost; A back; its state says T done, no event ever came: T completed
    once and never planned for B."""
    h, a, b = planned()
    h.feed(RobotLost(h.now, a))
    h.tick(0.2)
    h.feed(RobotAppeared(h.now, a))
    h.now += 5.0
    _report(h, a, ("o1", "t0", 1))
    st = h.last_status("o1")
    assert st.state == OrderState.COMPLETED and st.tasks[0].robot_id == a
    assert all(p.tasks == [] for p in h.plans if p.robot_id == b)
    n = len(h.statuses)
    _report(h, a, ("o1", "t0", 1))  # listed again until acknowledged: applied once
    assert len(h.statuses) == n and h.core.robots[a].applied == 1


def test_a_completion_is_journalled_once_however_often_it_is_listed() -> None:
    h, a, _ = planned()
    written: list[SaveEvent] = []
    for _ in range(3):
        st = RobotState(stamp=h.now, robot_id=a, pose=Pose2D(x=1.0, y=1.0), speed=0.0,
                        mode=RobotMode.IDLE, incarnation="a1", done_seq=1,
                        done=[DoneTask(order_id="o1", task_id="t0", seq=1, arrived_at=0.0,
                                       done_at=h.now)])
        for cmd in h.core.handle(RobotStateReceived(h.now, a, st.to_bytes())):
            written += [op for op in getattr(cmd, "ops", ()) if isinstance(op, SaveEvent)]
        h.now += 0.1
    assert [(e.kind, e.task_id) for e in written] == [("task_done", "t0")]


def test_the_next_plan_acknowledges_what_was_applied() -> None:
    """After a reconcile, plans to that robot carry done_ack (incarnation, seq)."""
    h, a, _ = planned(("s01", 0, 300), ("s16", 0, 300))
    _report(h, a, ("o1", "t0", 1))
    h.core.robots[a].triggered = True
    h.core.dirty = True
    h.tick(0.2)
    ack = h.last_plan(a).done_ack
    assert ack is not None and (ack.incarnation, ack.seq) == ("a1", 1)


def test_a_completion_of_a_task_never_given_to_the_robot_is_ignored() -> None:
    h, a, b = planned()
    _report(h, b, ("o1", "t0", 1))
    assert h.last_status("o1").state != OrderState.COMPLETED


def test_a_new_agent_process_starts_its_sequence_again() -> None:
    """A restarted agent (new incarnation) counts from 1: its seq 1 is not taken as seen."""
    h, a, _ = planned(("s01", 0, 300), ("s16", 0, 300))
    other = next(t.task_id for t in h.last_status("o1").tasks if t.robot_id == a)
    _report(h, a, ("o1", other, 1), incarnation="old")
    rest = [t.task_id for t in h.last_status("o1").tasks if t.task_id != other]
    for tid in rest:
        task = h.core.book.task("o1", tid)
        assert task is not None
        task.robot_id = a
        _report(h, a, ("o1", tid, 1), incarnation="new")
    assert h.last_status("o1").state == OrderState.COMPLETED


def test_suspect_keeps_its_tasks_then_they_move() -> None:
    """For suspect_s the lost robot's task is not planned for anyone; after it, it is."""
    h, a, b = planned()
    h.feed(RobotLost(h.now, a))
    bound = h.core.config.dispatcher.suspect_s
    assert h.core.next_due() == h.now + bound  # the service ticks then, not a period late
    for _ in range(3):
        h.tick(bound / 4)  # 3/4 of the bound
    assert h.last_status("o1").tasks[0].robot_id == a
    assert all(p.tasks == [] for p in h.plans if p.robot_id == b)
    h.tick(h.core.config.dispatcher.suspect_s)
    assert h.last_status("o1").tasks[0].robot_id == b


def test_a_link_outage_is_not_a_lost_robot() -> None:
    """Every token dropped because the dispatcher's own router went: nobody is reassigned
    while the link is down, and only after the rejoin grace once it is back."""
    h, a, b = planned()
    for rid in (a, b):
        h.feed(RobotLost(h.now, rid, link_up=False))
    for _ in range(20):
        h.now += 1.0
        h.feed(Tick(h.now, link_up=False))
    assert h.last_status("o1").tasks[0].robot_id == a
    h.now += 0.2
    h.feed(Tick(h.now, link_up=True))
    h.feed(RobotAppeared(h.now, b))  # b's token is seen again, a's is not
    for _ in range(3):
        h.tick(0.2)
    assert h.last_status("o1").tasks[0].robot_id == a  # still within the rejoin grace
    from dispatcher.core import REJOIN_WALL_S

    h.tick(REJOIN_WALL_S * h.core.clock.speed + h.core.config.dispatcher.suspect_s)
    assert h.last_status("o1").tasks[0].robot_id == b


def test_a_task_leaves_a_robot_only_once_it_drives_a_plan_without_it() -> None:
    """Hand-over on confirmation: B may not get T while A's state names a plan with T."""
    h, a, b = planned()
    plan_a = h.last_plan(a)
    _report(h, a, revision=plan_a.revision)  # A drives the plan holding T
    task = h.core.book.task("o1", "t0")
    assert task is not None
    h.core.book.unassign(task)  # as when A's next plan leaves T out
    assert h.core._holder_elsewhere(task.key, b) == a
    h.core._send(h.core.robots[a], plan_a.model_copy(update={
        "revision": h.core.revision + 1, "tasks": []}), _Out())
    assert h.core._holder_elsewhere(task.key, b) == a  # sent, not yet confirmed
    _report(h, a, revision=h.core.revision)  # A reports the plan without T
    assert h.core._holder_elsewhere(task.key, b) is None


def test_a_refusal_named_in_the_state_triggers_a_replan() -> None:
    """The plan_rejected event was lost; the state's rejected_revision is heard instead."""
    h, a, _ = planned()
    rev = h.last_plan(a).revision
    h.core.robots[a].triggered = False
    _report(h, a, rejected=(h.core.plan_id(a), rev))
    assert rev in h.core.robots[a].refused


def test_plan_ids_carry_the_dispatcher_incarnation() -> None:
    """A fresh dispatcher's plans differ in id, so agents take them even at revision 0."""
    h, a, _ = planned()
    assert h.last_plan(a).plan_id == f"{a}.{h.core.incarnation}"



def _outcome(h: Harness, given: dict[str, str]) -> PlanReady:
    """A planning result giving each robot the task of order `given[robot]` at a station."""
    robots = {}
    for rid, oid in given.items():
        task = h.core.book.task(oid, "t0")
        assert task is not None
        wps = (Waypoint(x=1.0, y=1.0, theta=0.0, t=h.now),
               Waypoint(x=2.0, y=1.0, theta=0.0, t=h.now + 1.0))
        robots[rid] = RobotOutcome(rid, wps, (PlannedTask(oid, "t0", 1, task.window, 1.0,
                                                          h.now + 1.0),), True, None, 0)
    return PlanReady(h.now, PlanningOutcome(h.now, robots))


def test_two_robots_trading_tasks_do_not_wait_for_each_other() -> None:
    """A holds a, B holds b, the planner swaps them: each gets its plan without the task
    the other still holds (not no plan at all, which left both waiting for ever), and once
    both report those plans the swap goes through. Nobody ever holds a task twice."""
    h = Harness.make(fast_fleet(2))
    h.all_alive()
    h.inline_planning = False
    h.submit(order("oa", ("s01", 0, 300)))
    h.submit(order("ob", ("s16", 0, 300)))
    h.pending.clear()
    h.feed(_outcome(h, {"r1": "oa", "r2": "ob"}))
    for rid in ("r1", "r2"):
        _report(h, rid, revision=h.last_plan(rid).revision)
    n = len(h.plans)
    h.feed(_outcome(h, {"r1": "ob", "r2": "oa"}))
    assert sorted(p.robot_id for p in h.plans[n:]) == ["r1", "r2"]
    assert all(p.tasks == [] for p in h.plans[n:])
    for rid in ("r1", "r2"):
        _report(h, rid, revision=h.last_plan(rid).revision)
    h.feed(_outcome(h, {"r1": "ob", "r2": "oa"}))
    assert [t.order_id for t in h.last_plan("r1").tasks] == ["ob"]
    assert [t.order_id for t in h.last_plan("r2").tasks] == ["oa"]


def test_an_arrival_under_a_plan_already_replaced_leaves_the_task_to_be_planned() -> None:
    """Seen in benchmarks/dense.py (seed 2): A's new plan left T out (T back to pending),
    then A reported arriving at T under its old plan. Taken as arrived, T was held by A,
    which no longer had it: nobody served it until the run ended. The arrival is for a
    plan that is gone: T stays to be planned (A, standing there, may get it again)."""
    h, a, _ = planned()
    plan_a = h.last_plan(a)
    task = h.core.book.task("o1", "t0")
    assert task is not None
    h.core.book.unassign(task)
    h.core._send(h.core.robots[a], plan_a.model_copy(update={
        "revision": h.core.revision + 1, "tasks": []}), _Out())
    h.event(a, EventKind.TASK_ARRIVED, "o1", "t0", revision=plan_a.revision)
    assert task.state == TaskState.PENDING
    req = h.core.planning_request(h.now)
    assert req is not None and ("o1", "t0") in {t.key for t in req.tasks}
    # Under the plan in force, an arrival counts as before.
    h.core._send(h.core.robots[a], plan_a.model_copy(update={
        "revision": h.core.revision + 1}), _Out())
    h.event(a, EventKind.TASK_ARRIVED, "o1", "t0", revision=h.core.revision)
    assert task.state == TaskState.ARRIVED


def test_a_task_a_run_drops_from_its_robot_is_planned_again() -> None:
    """Seen in tests/reliability/test_faults.py under load: a run sent a robot a plan
    without a task it held and gave it to nobody; the task went back to the pool, and
    with both robots idle nothing planned it until its window closed, 590 fleet s later.
    Back in the pool, it starts a run at the next tick."""
    from dispatcher.scheduler import solve

    h, rid, _ = planned(("s01", 0, 3000))
    h.inline_planning = False
    h.event(rid, EventKind.REPLAN_REQUESTED, revision=h.last_plan(rid).revision)
    h.tick(0.2)
    (start,) = h.pending
    h.pending.clear()
    out = solve(start.request, h.core.roadmap)
    ro = out.robots[rid]
    dropped = dataclasses.replace(out, robots={**out.robots, rid: dataclasses.replace(
        ro, tasks=(), changed=True)})
    h.feed(PlanReady(h.now, dropped))
    assert h.last_status("o1").tasks[0].state == TaskState.PENDING
    h.tick(0.2)
    (again,) = h.pending
    assert [t.task_id for t in again.request.tasks] == ["t0"]
