"""What crosses to the planning worker: only the plans it lacks; back, only what is read."""

from __future__ import annotations

import os
import pickle
import signal
import threading

import pytest

from dispatcher.core import Event, PlanFailed, PlanReady
from dispatcher.plancache import PlanCacheMiss, PlanSender, PlanStore, plan_key, slim
from dispatcher.scheduler import PlanningRequest, solve
from dispatcher.service import ProcessPlanner
from tests.dispatcher.harness import Harness, fast_fleet, order


def _planned_request(n_robots: int = 3) -> tuple[Harness, PlanningRequest]:
    """A request whose robots all drive plans (every robot got a task)."""
    h = Harness.make(fast_fleet(n_robots))
    h.all_alive()
    h.submit(order("o1", *((f"s0{i + 1}", 0, 600) for i in range(2 * n_robots))))
    h.tick(0.2)
    req = h.core.planning_request(h.now + 0.5)
    assert req is not None and sum(v.plan is not None for v in req.robots) >= 2
    return h, req


def _plans(packed_plans: tuple[object, ...]) -> int:
    return sum(isinstance(p, bytes) for p in packed_plans)


def test_only_plans_the_worker_does_not_hold_are_sent_and_unpacked_as_they_were() -> None:
    """The first request carries every plan, the next one with the same plans none; both
    come out of the worker's store equal to the request built, and far smaller."""
    h, req = _planned_request()
    sender, store = PlanSender(), PlanStore()
    first = sender.pack(req)
    with_plans = sum(v.plan is not None for v in req.robots)
    assert _plans(first.plans) == with_plans
    assert all(v.plan is None for v in first.request.robots)
    assert store.unpack(pickle.loads(pickle.dumps(first))) == req
    again = sender.pack(req)
    assert _plans(again.plans) == 0
    assert len(pickle.dumps(again)) < len(pickle.dumps(first)) / 2
    assert store.unpack(pickle.loads(pickle.dumps(again))) == req
    # New plans for some robots (another order planned): only those travel.
    h.submit(order("o2", ("s11", 0, 600), ("s12", 0, 600)))
    h.tick(0.2)
    nxt = h.core.planning_request(h.now + 0.5)
    assert nxt is not None
    held = {plan_key(v.plan) for v in req.robots if v.plan is not None}
    new = {v.robot_id for v in nxt.robots if v.plan is not None and plan_key(v.plan) not in held}
    assert new  # the test means something: some robot's plan changed
    packed = sender.pack(nxt)
    assert {v.robot_id for v, p in zip(nxt.robots, packed.plans, strict=True)
            if isinstance(p, bytes)} == new
    assert store.unpack(packed) == nxt


def test_a_fresh_worker_refuses_a_plan_it_never_got_and_a_forgetful_sender_sends_all() -> None:
    """A restarted worker holds nothing: a request naming its plans fails; once the sender
    forgets, the next request carries every plan again."""
    _, req = _planned_request()
    sender = PlanSender()
    sender.pack(req)
    named = sender.pack(req)
    with pytest.raises(PlanCacheMiss):
        PlanStore().unpack(named)
    sender.forget()
    full = sender.pack(req)
    assert _plans(full.plans) == sum(v.plan is not None for v in req.robots)
    assert PlanStore().unpack(full) == req


def test_a_restarted_worker_gets_every_plan_again() -> None:
    """The worker process killed between two runs: the next run (or, if the death was not
    yet noticed, the one after it, as the core retries) plans with a full view again."""
    _, req = _planned_request()
    rm = Harness.make(fast_fleet(3)).core.roadmap
    robot = fast_fleet(3).robots[0]
    planner = ProcessPlanner(rm, robot.kinematics, robot.footprint)
    try:
        def run() -> Event:
            got: list[Event] = []
            done = threading.Event()

            def finished(ev: Event) -> None:
                got.append(ev)
                done.set()

            planner.submit(req, finished)
            assert done.wait(120), "no planning result"
            return got[0]

        first = run()
        assert isinstance(first, PlanReady), first
        pids = list(planner._pool._processes)  # noqa: SLF001 - the worker to kill
        assert len(pids) == 1
        os.kill(pids[0], signal.SIGKILL)
        results = [run()]
        if isinstance(results[0], PlanFailed):
            results.append(run())  # the death was seen by this run: the core retries
        assert isinstance(results[-1], PlanReady), results
        assert planner.restarts == 1
        assert {rid: [t.key for t in ro.tasks] for rid, ro in results[-1].outcome.robots.items()} \
            == {rid: [t.key for t in ro.tasks] for rid, ro in first.outcome.robots.items()}
    finally:
        planner.close()


def test_a_slim_outcome_makes_the_same_plans_as_the_full_one() -> None:
    """The waypoints of robots a run left unchanged do not travel back, and the core,
    handed the slim result, sends the same plans and statuses as with the full one."""
    def setup() -> Harness:
        h = Harness.make(fast_fleet(4))
        h.all_alive()
        h.submit(order("o1", *((f"s0{i + 1}", 0, 600) for i in range(4))))
        h.tick(0.2)
        h.inline_planning = False
        h.submit(order("o2", ("s11", 0, 600)))  # a quick run: most robots held as they are
        return h

    full, lean = setup(), setup()
    req = full.pending.pop().request
    assert req == lean.pending.pop().request
    outcome = solve(req, full.core.roadmap)
    slimmed = slim(outcome)
    unchanged = [rid for rid, ro in outcome.robots.items() if not ro.changed and ro.waypoints]
    assert unchanged and all(slimmed.robots[r].waypoints == () for r in unchanged)
    assert all(slimmed.robots[r] == ro for r, ro in outcome.robots.items() if ro.changed)
    assert len(pickle.dumps(slimmed)) < len(pickle.dumps(outcome))
    n = len(full.plans)
    full.feed(PlanReady(full.now, outcome))
    lean.feed(PlanReady(lean.now, slimmed))
    assert full.plans[n:] and full.plans[n:] == lean.plans[n:]
    assert full.statuses == lean.statuses


def test_a_published_plan_travels_as_the_bytes_published() -> None:
    """A plan the service published goes to the worker as that very payload, not encoded
    again; one never published is encoded, to the same bytes."""
    _, req = _planned_request()
    with_plan = [v for v in req.robots if v.plan is not None]
    first, rest = with_plan[0], with_plan[1:]
    assert first.plan is not None
    payload = first.plan.to_bytes()
    sender = PlanSender()
    sender.published(first.plan, payload)
    packed = sender.pack(req)
    sent = dict(zip((v.robot_id for v in req.robots), packed.plans, strict=True))
    assert sent[first.robot_id] is payload
    assert all(sent[v.robot_id] == v.plan.to_bytes() for v in rest if v.plan is not None)
    assert PlanStore().unpack(packed) == req
