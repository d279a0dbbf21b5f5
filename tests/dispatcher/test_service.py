"""The service shell over the in-memory bus: queues, replies, cached plans, liveliness, map."""

from __future__ import annotations

import contextlib
import queue
import time

from dispatcher.bus import MemoryBus, key_matches
from dispatcher.core import DispatcherCore
from dispatcher.journal import Journal
from dispatcher.service import (
    QUERY,
    RESULT,
    DispatcherService,
    Inbox,
    InlinePlanner,
    robot_starts,
)
from schemas.fleet import FleetClock, FleetStatus
from schemas.keys import FleetKeys
from schemas.orders import OrderAccepted, OrderRejected, OrderState, OrderStatus, RejectCode
from schemas.robot import Plan, Pose2D, RobotMode, RobotState
from tests.dispatcher.harness import fast_fleet, order, warehouse_roadmap

KEYS = FleetKeys()


def _service(journal: Journal | None = None) -> tuple[DispatcherService, MemoryBus]:
    cfg = fast_fleet(2)
    rm = warehouse_roadmap(2)
    clock = FleetClock(epoch=time.time(), speed=10.0)
    core = DispatcherCore(cfg, clock, rm, robot_starts(cfg, rm))
    bus = MemoryBus()
    svc = DispatcherService(bus, core, KEYS, clock, journal, InlinePlanner(rm), b"{map}", 0.05)
    svc.start(fresh=True)
    return svc, bus


def test_key_matching() -> None:
    """`*` is one chunk, `**` any number of chunks (as zenoh)."""
    assert key_matches("a/*/c", "a/b/c") and not key_matches("a/*/c", "a/b/x/c")
    assert key_matches("a/**", "a") and key_matches("a/**", "a/b/c")
    assert key_matches("a/**/c", "a/c") and not key_matches("a/*", "a")


def test_query_is_answered_from_the_loop_not_the_callback() -> None:
    """A submission waits in the queue until the loop runs, then gets its reply."""
    svc, bus = _service()
    q = bus.query(KEYS.orders_submit(), order("o1", ("s01", 0, 300)).to_bytes())
    assert q.replies == []  # the callback only enqueued
    svc.pump()
    assert len(q.replies) == 1 and q.replies[0].ok
    assert OrderAccepted.from_bytes(q.replies[0].payload).order_id == "o1"
    statuses = [OrderStatus.from_bytes(p) for p in bus.published_on(KEYS.order_status("o1"))]
    assert statuses[0].state == OrderState.ACCEPTED


def test_plans_go_through_the_cache_and_map_is_served() -> None:
    """Plans are published cached per robot key; the map queryable answers at once."""
    svc, bus = _service()
    bus.set_alive(KEYS.robot_alive("r1"), True)
    bus.query(KEYS.orders_submit(), order("o1", ("s01", 0, 300)).to_bytes())
    for _ in range(5):
        svc.pump(0.06)
    cached = Plan.from_bytes(bus.cached[KEYS.robot_plan("r1")])
    assert cached.robot_id == "r1" and [t.task_id for t in cached.tasks] == ["t0"]
    m = bus.query(KEYS.map(), b"")
    assert m.replies[0].payload == b"{map}"
    assert bus.published_on(KEYS.map()) == [b"{map}"]
    assert KEYS.dispatcher_alive() in bus.tokens
    fs = [FleetStatus.from_bytes(p) for p in bus.published_on(KEYS.fleet_status())]
    assert fs and fs[-1].robots[0].alive


def test_lost_token_replans_onto_the_other_robot() -> None:
    """A robot's token going away moves its task to the other live robot."""
    svc, bus = _service()
    bus.set_alive(KEYS.robot_alive("r1"), True)
    bus.query(KEYS.orders_submit(), order("o1", ("s01", 0, 300)).to_bytes())
    for _ in range(3):
        svc.pump(0.06)
    bus.set_alive(KEYS.robot_alive("r2"), True)
    bus.set_alive(KEYS.robot_alive("r1"), False)
    # r1 is suspect for suspect_s (1 fleet s = 0.1 s wall at x10), then its task moves.
    for _ in range(40):
        svc.pump(0.06)
        if KEYS.robot_plan("r2") in bus.cached:
            break
    assert Plan.from_bytes(bus.cached[KEYS.robot_plan("r1")]).tasks == []
    assert [t.task_id for t in Plan.from_bytes(bus.cached[KEYS.robot_plan("r2")]).tasks] == ["t0"]


def test_a_planning_result_is_handled_at_the_time_it_arrives() -> None:
    """The worker stamps a result with its request's time; the loop restamps it on arrival.

    Otherwise the next run started on it, the plan's trim and the order's `planned`
    status would all be dated when the previous run began (measured: an order shown
    planned before it was accepted)."""
    svc, bus = _service()
    bus.set_alive(KEYS.robot_alive("r1"), True)
    bus.query(KEYS.orders_submit(), order("o1", ("s01", 0, 300)).to_bytes())
    for _ in range(3):
        svc.pump(0.06)
    statuses = [OrderStatus.from_bytes(p) for p in bus.published_on(KEYS.order_status("o1"))]
    first: dict[OrderState, float] = {}
    for st in statuses:
        first.setdefault(st.state, st.stamp)
    assert first[OrderState.PLANNED] > first[OrderState.ACCEPTED]  # planning took a while
    assert max(svc.core.latency.values()) > 0.0  # request -> result, in fleet seconds


def test_garbage_on_robot_keys_is_ignored() -> None:
    """Undecodable states and events are counted, never raised."""
    svc, bus = _service()
    bus.put(KEYS.robot_state("r1"), b"\x00garbage")
    bus.put(KEYS.robot_events("r9"), b"{}")
    svc.pump()
    assert svc.core.stats["bad_states"] == 1 and svc.core.stats["bad_events"] == 1
    assert svc.stats.internal_errors == 0


def test_close_refuses_what_is_still_queued(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Shutting down answers queued queries with `internal` and closes the journal."""
    svc, bus = _service(Journal(tmp_path / "j.db"))
    q = bus.query(KEYS.orders_submit(), order("o1", ("s01", 0, 300)).to_bytes())
    svc.close()
    rej = OrderRejected.from_bytes(q.replies[0].payload)
    assert not q.replies[0].ok and rej.code == RejectCode.INTERNAL


def test_queries_then_planning_results_are_handled_before_states_queued_earlier() -> None:
    """The loop's inbox: a submit queued behind a burst of states comes out first, then a
    planning result; states and events keep their order among themselves."""
    box = Inbox()
    for i in range(3):
        box.put(("state", i))
    box.put(("planned", 0), RESULT)
    box.put(("submit", 1), QUERY)
    box.put(("status", 2), QUERY)
    box.put(("event", 3))
    out = [box.get_nowait() for _ in range(7)]
    assert out == [("submit", 1), ("status", 2), ("planned", 0), ("state", 0), ("state", 1),
                   ("state", 2), ("event", 3)]


def test_a_burst_of_states_of_one_robot_is_decoded_once_keeping_the_latest(
        monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """States of a robot queued behind each other: only the newest is decoded and taken;
    another robot's state between them and an event after them are handled as before."""
    svc, bus = _service()
    decoded: list[bytes] = []
    real = RobotState.from_bytes.__func__  # type: ignore[attr-defined]

    def counting(cls, payload):  # type: ignore[no-untyped-def]
        decoded.append(bytes(payload))
        return real(cls, payload)

    monkeypatch.setattr(RobotState, "from_bytes", classmethod(counting))
    now = svc.clock.now()

    def state(rid: str, x: float, dt: float) -> bytes:
        return RobotState(stamp=now + dt, robot_id=rid, pose=Pose2D(x=x, y=1.0), speed=0.0,
                          mode=RobotMode.IDLE).to_bytes()

    burst = [state("r1", 1.0 + i, 0.01 * i) for i in range(5)]
    for i, payload in enumerate(burst):
        bus.put(KEYS.robot_state("r1"), payload)
        if i == 2:
            bus.put(KEYS.robot_state("r2"), state("r2", 9.0, 0.0))
    bus.put(KEYS.robot_events("r1"), b"{}")  # an event is never dropped
    svc.pump()
    assert decoded == [state("r2", 9.0, 0.0), burst[-1]]
    st = svc.core.robots["r1"].state
    assert st is not None and st.pose.x == 5.0
    assert svc.inbox.superseded == 4
    assert svc.core.stats["bad_events"] == 1
    # The next state of r1 is decoded again: nothing is held back once handled.
    bus.put(KEYS.robot_state("r1"), state("r1", 7.0, 0.1))
    svc.pump()
    assert len(decoded) == 3 and svc.core.robots["r1"].state.pose.x == 7.0  # type: ignore[union-attr]


def test_a_superseded_state_gives_way_to_its_successor_in_arrival_order() -> None:
    """The newest state of a key comes out where it arrived, after what came before it;
    keys do not replace each other, and a query still goes first."""
    box = Inbox()
    box.put_state("a", b"a1")
    box.put(("event", 1))
    box.put_state("b", b"b1")
    box.put_state("a", b"a2")
    box.put(("submit", 2), QUERY)
    out = []
    with contextlib.suppress(queue.Empty):
        while True:
            out.append(box.get_nowait())
    assert out == [("submit", 2), ("event", 1), ("state", ("b", b"b1")),
                   ("state", ("a", b"a2"))]
    assert box.superseded == 1
