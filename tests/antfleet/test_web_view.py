"""The dashboard's view model, folded from bus payloads without a bus."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from antfleet.web import view as view_mod
from antfleet.web.forms import FormError, order_from_form
from antfleet.web.orders import is_late
from antfleet.web.view import FleetView, holds, plan_frame
from schemas.fleet import FleetClock, FleetStatus, MapMessage, Station
from schemas.keys import FleetKeys
from schemas.orders import OrderState, OrderStatus, TaskState, TaskStatus, TimeWindow
from schemas.robot import (
    Conflict,
    EventKind,
    Plan,
    PlanTask,
    Pose2D,
    RobotEvent,
    RobotMode,
    RobotState,
    Waypoint,
)

K = FleetKeys("f")


def state(rid: str = "r1", x: float = 1.0, stamp: float = 10.0, **kw: object) -> bytes:
    return RobotState(robot_id=rid, pose=Pose2D(x=x, y=2.0, theta=0.5), speed=0.5,
                      mode=RobotMode.MOVING, stamp=stamp, **kw).to_bytes()  # type: ignore[arg-type]


def plan(rid: str = "r1", revision: int = 1) -> Plan:
    wps = [Waypoint(x=float(i), y=0.0, theta=0.0, t=float(i)) for i in range(5)]
    wps.insert(3, wps[2])  # a hold: the same point repeated
    tasks = [PlanTask(task_id="a", order_id="o1", waypoint_index=2,
                      window=TimeWindow(earliest=0, latest=50)),
             PlanTask(task_id="b", order_id="o2", waypoint_index=5,
                      window=TimeWindow(earliest=0, latest=90))]
    return Plan(robot_id=rid, plan_id=f"{rid}.x", revision=revision, waypoints=wps, tasks=tasks)


def status(oid: str, st: OrderState, eta: float | None = 20.0, latest: float = 30.0,
           task: TaskState = TaskState.ASSIGNED) -> bytes:
    return OrderStatus(order_id=oid, state=st, accepted_at=5.0, tasks=[TaskStatus(
        task_id="t1", station="s01", window=TimeWindow(earliest=5, latest=latest), state=task,
        robot_id="r1", eta=eta)]).to_bytes()


def fleet_status(**kw: object) -> bytes:
    return FleetStatus(fleet="f", clock=FleetClock(epoch=1.0, speed=10.0), **kw  # type: ignore[arg-type]
                       ).to_bytes()


def test_state_shows_pose_and_counts_distance() -> None:
    """A robot's state gives its pose and mode; the distance driven adds up its steps."""
    v = FleetView("f")
    assert v.apply(K.robot_state("r1"), state(x=1.0, stamp=1.0))
    assert v.apply(K.robot_state("r1"), state(x=4.0, stamp=2.0))
    r = v.changes(0, None)["robots"][0]
    assert (r["robot_id"], r["x"], r["mode"], r["alive"]) == ("r1", 4.0, "moving", True)
    assert r["distance_m"] == 3.0 and r["battery"] is None


def test_untrusted_payloads_are_dropped_and_counted() -> None:
    """Undecodable bytes, a robot id unlike its key's, another fleet: counted, not shown."""
    v = FleetView("f")
    assert not v.apply(K.robot_state("r1"), b"{not json")
    assert not v.apply(K.robot_state("r2"), state("r1"))
    assert not v.apply(FleetKeys("other").robot_state("r1"), state("r1"))
    assert not v.apply(K.order_status("o9"), status("o1", OrderState.ACCEPTED))
    assert v.robots == {} and v.orders == {}
    assert sum(v.dropped.values()) == 4


def test_an_older_state_does_not_move_the_robot_back() -> None:
    """States overtaken on the way are ignored."""
    v = FleetView("f")
    v.apply(K.robot_state("r1"), state(x=5.0, stamp=9.0))
    v.apply(K.robot_state("r1"), state(x=1.0, stamp=3.0))
    assert v.robots["r1"].state is not None and v.robots["r1"].state.pose.x == 5.0


def test_plan_path_drops_holds_and_next_task_follows_progress() -> None:
    """The path keeps each waypoint's index; the next task is the first one ahead."""
    v = FleetView("f")
    p = plan()
    v.apply(K.robot_plan("r1"), p.to_bytes())
    frame = plan_frame(v.robots["r1"])
    assert [q[2] for q in frame["points"]] == [0, 1, 2, 4, 5]
    assert frame["holds"] == []  # the repeated point has no time span: a corner, not a hold
    v.apply(K.robot_state("r1"), state(plan_id=p.plan_id, revision=1, waypoint_index=3))
    r = v.changes(0, None)["robots"][0]
    assert r["on_plan"] and r["next"]["task_id"] == "b" and r["next"]["x"] == 4.0
    v.apply(K.robot_state("r1"), state(stamp=11.0, plan_id=p.plan_id, revision=1,
                                       waypoint_index=3, task_id="a"))
    assert v.changes(0, None)["robots"][0]["next"]["task_id"] == "a"  # its current task


def test_long_plans_are_thinned(monkeypatch: pytest.MonkeyPatch) -> None:
    """A path is bounded in points, its last point kept."""
    monkeypatch.setattr(view_mod, "MAX_PATH_POINTS", 10)
    wps = [Waypoint(x=float(i), y=0.0, theta=0.0, t=float(i)) for i in range(100)]
    v = FleetView("f")
    v.apply(K.robot_plan("r1"), Plan(robot_id="r1", plan_id="r1.x", revision=0,
                                     waypoints=wps).to_bytes())
    pts = plan_frame(v.robots["r1"])["points"]
    assert len(pts) <= 11 and pts[-1][2] == 99


def test_changes_since_a_cursor_send_only_what_moved() -> None:
    """Orders, plans and events come once; robots come every frame."""
    v = FleetView("f")
    v.apply(K.order_status("o1"), status("o1", OrderState.PLANNED))
    v.apply(K.robot_plan("r1"), plan().to_bytes())
    first = v.changes(0, 0.0)
    assert [o["order_id"] for o in first["orders"]] == ["o1"] and len(first["plans"]) == 1
    assert [e["what"] for e in first["events"]] == ["planned"]
    v.apply(K.order_status("o1"), status("o1", OrderState.PLANNED))  # the same, put again
    again = v.changes(first["seq"], 0.0)
    assert again["orders"] == [] and again["plans"] == [] and again["events"] == []
    assert len(again["robots"]) == 1
    v.apply(K.order_status("o1"), status("o1", OrderState.COMPLETED, task=TaskState.DONE))
    third = v.changes(first["seq"], 0.0)
    assert [o["state"] for o in third["orders"]] == ["completed"]


def test_open_orders_turn_late_as_time_passes() -> None:
    """An open order is marked late once its ETA or the clock passes its latest."""
    v = FleetView("f")
    v.apply(K.order_status("o1"), status("o1", OrderState.PLANNED, eta=20.0, latest=30.0))
    v.apply(K.order_status("o2"), status("o2", OrderState.PLANNED, eta=40.0, latest=30.0))
    v.advance(10.0)
    assert {o: v.orders[o].late for o in v.orders} == {"o1": False, "o2": True}
    seq = v.seq
    v.advance(31.0)
    assert v.orders["o1"].late and [o["order_id"] for o in v.changes(seq, 31.0)["orders"]] == \
        ["o1"]
    row = v.orders["o1"].row
    assert not is_late({**row, "state": "completed", "final": True}, 99.0)
    assert is_late({**row, "state": "failed", "final": True}, 0.0)


def test_orders_are_bounded_final_ones_evicted_first(monkeypatch: pytest.MonkeyPatch) -> None:
    """Past the bound, the final order updated longest ago leaves."""
    monkeypatch.setattr(view_mod, "MAX_ORDERS", 3)
    v = FleetView("f")
    v.apply(K.order_status("a"), status("a", OrderState.PLANNED))
    v.apply(K.order_status("b"), status("b", OrderState.COMPLETED, task=TaskState.DONE))
    v.apply(K.order_status("c"), status("c", OrderState.PLANNED))
    v.apply(K.order_status("d"), status("d", OrderState.PLANNED))
    assert sorted(v.orders) == ["a", "c", "d"]


def test_robots_and_events_are_bounded(monkeypatch: pytest.MonkeyPatch) -> None:
    """No more robots than the bound; the event feed keeps the latest."""
    monkeypatch.setattr(view_mod, "MAX_ROBOTS", 2)
    v = FleetView("f")
    for rid in ("r1", "r2", "r3"):
        v.apply(K.robot_state(rid), state(rid))
    assert sorted(v.robots) == ["r1", "r2"] and v.dropped["too_many_robots"] == 1
    for i in range(view_mod.MAX_EVENTS + 5):
        v.apply(K.robot_events("r1"), RobotEvent(robot_id="r1", kind=EventKind.FAULT,
                                                 reason=f"x{i}").to_bytes())
    assert len(v.events) == view_mod.MAX_EVENTS and v.kpis.faults == view_mod.MAX_EVENTS + 5


def test_kpis_from_events_and_fleet_status() -> None:
    """Conflicts and replan requests are counted; rates use the dispatcher's counts."""
    v = FleetView("f")
    v.apply(K.robot_events("r1"), RobotEvent(robot_id="r1", kind=EventKind.CONFLICT_DETECTED,
                                             conflict=Conflict(robots=["r1", "r2"], x=1, y=2,
                                                               t=3)).to_bytes())
    v.apply(K.robot_events("r1"), RobotEvent(robot_id="r1",
                                             kind=EventKind.REPLAN_REQUESTED).to_bytes())
    v.apply(K.fleet_status(), fleet_status(orders_by_state={"completed": 3, "late": 1,
                                                            "failed": 1}))
    k = v.kpi_frame()
    assert (k["conflicts"], k["replans_requested"]) == (1, 1)
    assert k["completion"] == pytest.approx(0.8) and k["on_time"] == pytest.approx(0.75)
    assert v.clock is not None and v.clock.speed == 10.0


def test_tokens_and_map() -> None:
    """Liveliness marks robots and the dispatcher; the map is kept as sent."""
    v = FleetView("f")
    v.apply_token(K.dispatcher_alive(), True)
    v.apply_token(K.robot_alive("r1"), True)
    v.apply_token(K.robot_alive("r1"), False)
    assert v.dispatcher_alive and not v.robots["r1"].alive
    m = MapMessage(name="m", resolution=0.1, width=2, height=1, occupancy_rle=[1, 1],
                   stations=[Station(name="s1", x=0.1, y=0.0, node=0)])
    v.apply(K.map(), m.to_bytes())
    assert v.map_json == m.to_bytes() and v.map_seq > 0


@settings(max_examples=200, deadline=None)
@given(kind=st.sampled_from(["state", "plan", "events", "status", "fleet", "map"]),
       payload=st.binary(max_size=300) | st.text(max_size=300).map(str.encode))
def test_no_payload_raises(kind: str, payload: bytes) -> None:
    """Whatever the bus sends, folding it does not raise."""
    key = {"state": K.robot_state("r1"), "plan": K.robot_plan("r1"),
           "events": K.robot_events("r1"), "status": K.order_status("o1"),
           "fleet": K.fleet_status(), "map": K.map()}[kind]
    v = FleetView("f")
    v.apply(key, payload)
    v.advance(1.0)
    v.changes(0, 1.0)


def test_form_makes_a_one_task_order() -> None:
    """The form's fields become one task; a bad field is a FormError naming it."""
    o = order_from_form({"station": "s01", "earliest": "0", "latest": "300",
                         "service": ""}, "web-1")
    assert o.order_id == "web-1" and o.tasks[0].window.latest == 300.0
    assert o.tasks[0].service_time == 0.0
    for bad, what in [({"station": "s01", "earliest": "x", "latest": 1}, "earliest"),
                      ({"earliest": 0, "latest": 1}, "station"),
                      ({"station": "s01", "earliest": 5, "latest": 1}, "earliest"),
                      ({"station": "s 1", "earliest": 0, "latest": 1}, "station"),
                      ([1, 2], "JSON object")]:
        with pytest.raises(FormError, match=what):
            order_from_form(bad, "web-1")


def test_holds_are_where_a_plan_keeps_the_robot_in_place() -> None:
    """A run of waypoints at one point over a time span is a hold, with its interval."""
    wps = [Waypoint(x=0, y=0, theta=0, t=0), Waypoint(x=1, y=0, theta=0, t=1),
           Waypoint(x=1, y=0, theta=1, t=1.5), Waypoint(x=1, y=0, theta=1, t=4),
           Waypoint(x=2, y=0, theta=0, t=5)]
    p = Plan(robot_id="r1", plan_id="r1.x", revision=0, waypoints=wps)
    assert holds(p) == [{"x": 1.0, "y": 0.0, "from": 1.0, "until": 4.0, "last_index": 3}]


def test_f1_to_f4_so_far_are_the_run_analysis_figures() -> None:
    """A robot drives an L (4 m east, 4 m north, states 0.1 m apart) after an order was
    accepted at t=5 and a task is done at t=25: the KPIs show f1-f4 as `antfleet analyze`
    works them out (simplified path, planner.metrics), f2 from acceptance to the task."""
    from fleetlog.analyze import simplify
    from planner.metrics import path_metrics

    v = FleetView("f", turn_threshold=0.3)
    assert v.apply(K.order_status("o1"), status("o1", OrderState.ACCEPTED))
    pts = [(0.1 * i, 0.0) for i in range(41)] + [(4.0, 0.1 * i) for i in range(1, 41)]
    for i, (x, y) in enumerate(pts):
        assert v.apply(K.robot_state("r1"), RobotState(
            robot_id="r1", pose=Pose2D(x=x, y=y, theta=0.0), speed=1.0,
            mode=RobotMode.MOVING, stamp=5.0 + 0.1 * i).to_bytes())
    assert v.apply(K.robot_events("r1"), RobotEvent(
        robot_id="r1", kind=EventKind.TASK_DONE, order_id="o1", task_id="t1",
        stamp=25.0).to_bytes())
    v.kpis.states_since = 10**6  # as after a second of states: worked out again
    k = v.changes(0, None)["kpis"]
    ref = path_metrics(simplify(np.asarray(pts)), 0.3)
    assert (k["f1_m"], k["f3_turns"], k["f4_rad"]) == (round(ref.length, 1), ref.turns,
                                                       round(ref.f4, 2))
    assert k["f1_m"] == 8.0 and k["f3_turns"] == 1 and k["f2_s"] == 20.0
