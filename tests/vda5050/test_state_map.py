"""state -> RobotState and task signals; connection, instant actions, factsheet check."""

from __future__ import annotations

import json
import math
from datetime import UTC, datetime
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from schemas.config import Footprint, Kinematics, RobotConfig
from schemas.robot import EventKind, RobotMode
from tests.vda5050 import samples
from tests.vda5050.conftest import Check
from tests.vda5050.test_messages import JSON, _mutate
from tests.vda5050.test_order_map import SETTINGS, line, make_plan
from vda5050.connection_map import Link, connection, link_of
from vda5050.errors import PositionUnknown, VdaError
from vda5050.factsheet_check import check_factsheet
from vda5050.instant_map import cancel_order, factsheet_request, start_pause, stop_pause
from vda5050.messages import Connection, ConnectionState, Factsheet, State
from vda5050.order_map import OrderTrack, action_id, new_order
from vda5050.state_map import TaskOutcome, read_state, signal_event, task_signals
from vda5050.topics import HeaderStamper, Topic

NOW = datetime(2026, 12, 21, 18, 0, tzinfo=UTC)


def state(**changes: Any) -> State:
    doc = samples.state()
    for dotted, value in changes.items():
        node: Any = doc
        *path, last = dotted.split("__")
        for p in path:
            node = node[int(p) if p.isdigit() else p]
        node[last] = value
    return State.from_bytes(json.dumps(doc).encode())


def tracked() -> tuple[OrderTrack, dict[str, Any]]:
    """An order of 4 stops (a task on the third) and a state of the AGV driving it."""
    plan = make_plan(line(4, hold_at=[2]), tasks=[("o1", "t1", 2)], revision=6)
    order, track = new_order(plan, 4, HeaderStamper("antfleet", "r1").stamp(Topic.ORDER, NOW),
                             SETTINGS)
    doc = samples.state()
    doc.update(orderId=order.orderId, lastNodeId=order.nodes[2].nodeId, lastNodeSequenceId=4,
               driving=False, actionStates=[{"actionId": action_id("o1", "t1"),
                                             "actionType": "pick", "actionStatus": "RUNNING"}])
    return track, doc


def test_position_heading_speed_and_what_rides_beside() -> None:
    """Pose from agvPosition (theta wrapped), speed |(vx, vy)|; battery, errors, last node
    beside the RobotState, which has no field for them."""
    r = read_state(state(agvPosition__theta=4.0), "r1", 12.5)
    assert (r.state.robot_id, r.state.stamp) == ("r1", 12.5)
    assert (r.state.pose.x, r.state.pose.y) == (2.4, 1.0)
    assert r.state.pose.theta == pytest.approx(4.0 - 2 * math.pi)
    assert r.state.speed == pytest.approx(1.0)
    assert r.battery.batteryCharge == 80.0 and not r.battery.charging
    assert [e.errorType for e in r.errors] == ["noOrderToCancel"]
    assert (r.last_node_id, r.last_node_sequence_id, r.vda_order_id) == ("g", 4, "1234")
    assert r.state.plan_id is None  # no order of ours


@pytest.mark.parametrize("changes, mode", [
    ({}, RobotMode.MOVING),
    ({"errors__0__errorLevel": "FATAL"}, RobotMode.FAULT),
    ({"safetyState__eStop": "MANUAL"}, RobotMode.FAULT),
    ({"operatingMode": "MANUAL"}, RobotMode.FAULT),
    ({"driving": False, "safetyState__fieldViolation": True}, RobotMode.BLOCKED),
    ({"driving": False, "safetyState__eStop": "AUTOACK"}, RobotMode.BLOCKED),
    ({"driving": False, "paused": True, "nodeStates": []}, RobotMode.WAITING),
    ({"driving": False}, RobotMode.WAITING),
    ({"driving": False, "nodeStates": []}, RobotMode.IDLE),
    ({"operatingMode": "SEMIAUTOMATIC", "driving": False, "nodeStates": []}, RobotMode.IDLE),
])
def test_mode(changes: dict[str, Any], mode: RobotMode) -> None:
    assert read_state(state(**changes), "r1", 0.0).state.mode is mode


def test_a_running_task_action_is_serving_its_task() -> None:
    track, doc = tracked()
    r = read_state(State.from_bytes(json.dumps(doc).encode()), "r1", 3.0, track)
    assert (r.state.mode, r.state.task_id) == (RobotMode.SERVING, "t1")
    assert (r.state.plan_id, r.state.revision) == ("r1.inc7", 6)


def test_the_node_reached_gives_the_plan_waypoint() -> None:
    """At a stop: its first waypoint; driving on from it: its last (the hold's end)."""
    track, doc = tracked()
    stop = track.stops[2]
    assert stop.last == stop.first + 1
    standing = read_state(State.from_bytes(json.dumps(doc).encode()), "r1", 0.0, track)
    assert standing.state.waypoint_index == stop.first
    doc["driving"] = True
    leaving = read_state(State.from_bytes(json.dumps(doc).encode()), "r1", 0.0, track)
    assert leaving.state.waypoint_index == stop.last
    doc["lastNodeSequenceId"] = 5  # an edge's number: not a node of ours
    assert read_state(State.from_bytes(json.dumps(doc).encode()), "r1", 0.0,
                      track).state.waypoint_index == 0


def test_no_position_is_our_error() -> None:
    doc = samples.state()
    del doc["agvPosition"]
    with pytest.raises(PositionUnknown):
        read_state(State.from_bytes(json.dumps(doc).encode()), "r1", 0.0)
    with pytest.raises(PositionUnknown):
        read_state(state(agvPosition__positionInitialized=False), "r1", 0.0)


def test_an_overflowing_speed_is_our_error() -> None:
    with pytest.raises(VdaError, match="speed"):
        read_state(state(velocity__vx=1.7e308, velocity__vy=1.7e308), "r1", 0.0)


def test_finished_and_failed_task_actions_are_signals() -> None:
    """FINISHED -> done, FAILED -> failed, carrying the task; instant actions and ongoing
    ones are no signal; those already seen are not given again."""
    doc = samples.state()
    doc["actionStates"] = [
        {"actionId": "o1:t1", "actionType": "pick", "actionStatus": "FINISHED"},
        {"actionId": "o1:t2", "actionType": "drop", "actionStatus": "FAILED",
         "resultDescription": "station occupied"},
        {"actionId": "o2:t1", "actionStatus": "RUNNING"},
        {"actionId": "cancelOrder.4", "actionType": "cancelOrder", "actionStatus": "FINISHED"},
    ]
    msg = State.from_bytes(json.dumps(doc).encode())
    sigs = task_signals(msg)
    assert [(s.order_id, s.task_id, s.outcome) for s in sigs] == [
        ("o1", "t1", TaskOutcome.DONE), ("o1", "t2", TaskOutcome.FAILED)]
    assert all(s.vda_order_id == "1234" for s in sigs)
    assert [s.task_id for s in task_signals(msg, seen={sigs[0].key})] == ["t2"]
    assert len(task_signals(msg, seen={("an earlier order", "o1:t1")})) == 2
    done = signal_event(sigs[0], "r1", 4.0, "r1.inc7", 6)
    assert (done.kind, done.task_id, done.order_id, done.revision) == (
        EventKind.TASK_DONE, "t1", "o1", 6)
    failed = signal_event(sigs[1], "r1", 4.0)
    assert failed.kind is EventKind.FAULT and failed.task_id == "t2"
    assert failed.reason is not None and "station occupied" in failed.reason


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 50), max_size=5), JSON)
def test_any_parsed_state_maps_or_fails_with_our_error(path: list[int], value: Any) -> None:
    track, doc = tracked()
    try:
        msg = State.from_bytes(json.dumps(_mutate(doc, path, value)).encode())
        read_state(msg, "r1", 1.0, track)
        task_signals(msg)
    except VdaError:
        pass


def test_connection_states_map_to_liveliness(schema_valid: Check) -> None:
    st_ = HeaderStamper("KIT", "0001")
    for cs, link, alive in [(ConnectionState.ONLINE, Link.ONLINE, True),
                            (ConnectionState.OFFLINE, Link.OFFLINE, False),
                            (ConnectionState.CONNECTIONBROKEN, Link.BROKEN, False)]:
        msg = connection(st_.stamp(Topic.CONNECTION, NOW), cs)
        schema_valid("connection", msg)
        change = link_of(Connection.from_bytes(msg.to_bytes()))
        assert (change.serial_number, change.link, change.alive) == ("0001", link, alive)


def test_instant_actions_are_schema_valid(schema_valid: Check) -> None:
    st_ = HeaderStamper("antfleet", "r1")
    made = [f(st_.stamp(Topic.INSTANT_ACTIONS, NOW))
            for f in (cancel_order, start_pause, stop_pause, factsheet_request)]
    for msg in made:
        schema_valid("instantActions", msg)
    assert [m.actions[0].actionType for m in made] == ["cancelOrder", "startPause", "stopPause",
                                                       "factsheetRequest"]
    assert len({m.actions[0].actionId for m in made}) == 4
    assert made[0].actions[0].blockingType.value == "HARD"


def _sheet(**phys: Any) -> Factsheet:
    doc = samples.factsheet()
    doc["physicalParameters"].update(phys)
    return Factsheet.from_bytes(json.dumps(doc).encode())


ROBOT = RobotConfig(robot_id="r1", start="dock1",
                    kinematics=Kinematics(max_speed=1.0, max_accel=1.0, max_decel=1.0,
                                          rotation_rate=1.5),
                    footprint=Footprint(length=0.6, width=0.4))


def test_a_factsheet_that_fits_has_no_mismatch() -> None:
    assert check_factsheet(_sheet(), ROBOT) == []
    assert check_factsheet(_sheet(speedMax=2.0, width=0.3), ROBOT) == []  # we are cautious


def test_factsheet_mismatches_name_field_ours_and_theirs() -> None:
    found = check_factsheet(_sheet(speedMax=0.5, accelerationMax=0.5, angularSpeedMax=1.0,
                                   length=0.9), ROBOT)
    assert [(m.field, m.ours, m.theirs) for m in found] == [
        ("physicalParameters.speedMax", "1 m/s", "0.5 m/s"),
        ("physicalParameters.accelerationMax", "1 m/s^2", "0.5 m/s^2"),
        ("physicalParameters.angularSpeedMax", "1.5 rad/s", "1 rad/s"),
        ("physicalParameters.length/width", "rectangle 0.6 x 0.4 m", "0.9 x 0.4 m"),
    ]


def test_envelopes_kinematics_actions_and_optional_fields_are_checked() -> None:
    doc = samples.factsheet()
    doc["typeSpecification"]["agvKinematic"] = "THREEWHEEL"
    doc["agvGeometry"]["envelopes2d"].append(
        {"set": "safety", "polygonPoints": [{"x": 1.5, "y": 0.0}, {"x": 0, "y": 0.5},
                                            {"x": 0, "y": -0.5}]})
    doc["protocolFeatures"]["agvActions"] = doc["protocolFeatures"]["agvActions"][:1]
    doc["protocolFeatures"]["optionalParameters"].pop()
    sheet = Factsheet.from_bytes(json.dumps(doc).encode())
    fields = [m.field for m in check_factsheet(sheet, ROBOT)]
    assert fields == ["typeSpecification.agvKinematic", "agvGeometry.envelopes2d[safety]"] + [
        "protocolFeatures.agvActions"] * 4 + ["protocolFeatures.optionalParameters"]
    assert "agvGeometry.envelopes2d[safety]" not in [
        m.field for m in check_factsheet(sheet, ROBOT, envelope_sets={"mechanical"})]


def test_a_circle_footprint_must_hold_the_agv() -> None:
    round_robot = ROBOT.model_copy(update={"footprint": Footprint(shape="circle", radius=0.3)})
    found = check_factsheet(_sheet(), round_robot)
    assert "physicalParameters.length/width" in [m.field for m in found]  # 0.36 m corners
    big = ROBOT.model_copy(update={"footprint": Footprint(shape="circle", radius=0.4)})
    assert check_factsheet(_sheet(), big) == []
