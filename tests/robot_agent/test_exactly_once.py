"""The agent's side of exactly-once: completions in the state, no second service, gaps."""

from __future__ import annotations

from robot_agent.core import AgentCore
from schemas.config import FleetConfig, RobotConfig
from schemas.robot import DoneAck, EventKind, Plan, Pose2D, RobotEvent
from tests.robot_agent.helpers import timed_plan


def _core(max_gap: float = 1e9) -> tuple[AgentCore, Plan]:
    cfg = FleetConfig(fleet="t", robots=[RobotConfig(robot_id="r1", start=Pose2D(x=0, y=0))])
    core = AgentCore(cfg, "r1", Pose2D(x=0.0, y=0.0), 0.0, incarnation="inc1", max_gap=max_gap)
    plan = timed_plan("r1", [(0.0, 0.0), (3.0, 0.0)], 0.0, 1.0, cfg.robot("r1").kinematics,
                      tasks=[(1, 0.0, 2.0)])
    return core, plan


def _run(core: AgentCore, until: float, dt: float = 0.1, t0: float = 0.0) -> list[RobotEvent]:
    events: list[RobotEvent] = []
    t = t0
    while t < until:
        t += dt
        events += core.tick(t).events
    return events


def test_a_finished_task_stays_in_the_state_until_acknowledged() -> None:
    """task_done, then every state lists it (seq 1) until a plan acknowledges seq 1."""
    core, plan = _core()
    core.on_own_plan(plan.to_bytes())
    events = _run(core, 15.0)
    assert [e.kind for e in events if e.task_id].count(EventKind.TASK_DONE) == 1
    st = core.state_message(15.0)
    assert st.incarnation == "inc1" and st.done_seq == 1
    [done] = st.done
    assert (done.order_id, done.task_id, done.seq) == ("order1", plan.tasks[0].task_id, 1)
    assert done.arrived_at <= done.done_at
    ack = plan.model_copy(update={"revision": 5, "done_ack": DoneAck(incarnation="other", seq=1)})
    core.on_own_plan(ack.to_bytes())
    assert core.state_message(15.1).done  # another incarnation's ack does not count
    ack = plan.model_copy(update={"revision": 6, "done_ack": DoneAck(incarnation="inc1", seq=1)})
    core.on_own_plan(ack.to_bytes())
    assert core.state_message(15.2).done == [] and core.state_message(15.2).done_seq == 1


def test_a_plan_bringing_back_a_finished_task_is_not_served_twice() -> None:
    """The dispatcher missed the completion: the robot says done again, without a service."""
    core, plan = _core()
    core.on_own_plan(plan.to_bytes())
    _run(core, 15.0)
    again = timed_plan("r1", [(3.0, 0.0), (0.0, 0.0)], 0.0, 15.0, core.kin, revision=1)
    again = again.model_copy(update={"tasks": [plan.tasks[0].model_copy(
        update={"waypoint_index": 1})]})
    events = core.on_own_plan(again.to_bytes())
    assert [e.kind for e in events] == [EventKind.PLAN_ACCEPTED, EventKind.TASK_DONE]
    assert events[1].reason == "already done"
    later = _run(core, 30.0, t0=15.0)
    assert [e for e in later if e.task_id] == []  # no arrival, service or done again
    assert core.state_message(30.0).done_seq == 1


def test_a_tick_after_a_gap_past_the_lease_drops_the_plan() -> None:
    """Frozen past the lease (tasks handed to others): stand still, report nothing done."""
    core, plan = _core(max_gap=2.0)
    core.on_own_plan(plan.to_bytes())
    _run(core, 1.0)
    out = core.tick(12.0)  # 11 fleet s in one tick: the whole plan would be done
    assert [e.kind for e in out.events] == [EventKind.FAULT]
    assert "plan dropped" in (out.events[0].reason or "")
    assert out.state is not None and out.state.revision is None and out.state.done == []
    assert [e for e in _run(core, 20.0, t0=12.0) if e.task_id] == []
    assert core.on_own_plan(plan.to_bytes()) == []  # the same plan again: stale, not resumed


def test_a_refused_plan_is_refused_again_and_named_in_the_state() -> None:
    """A plan_rejected that fell in a gap is heard: again on redelivery, and in every state."""
    core, plan = _core()
    far = plan.model_copy(update={"plan_id": "far", "waypoints": [
        w.model_copy(update={"x": w.x + 9.0}) for w in plan.waypoints]})
    [first] = core.on_own_plan(far.to_bytes())
    [second] = core.on_own_plan(far.to_bytes())
    assert first.kind == second.kind == EventKind.PLAN_REJECTED
    assert first.reason == second.reason
    st = core.state_message(0.1)
    assert (st.rejected_plan_id, st.rejected_revision) == ("far", far.revision)
