"""state -> RobotState, and task actions that ended -> task signals."""

from __future__ import annotations

import json
import math
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from schemas.robot import EventKind, RobotMode
from tests.vda5050 import samples
from tests.vda5050.samples import NOW, SETTINGS, line, make_plan
from vda5050.errors import PositionUnknown, VdaError
from vda5050.messages import State
from vda5050.order_map import OrderTrack, action_id, new_order
from vda5050.state_map import TaskOutcome, read_state, signal_event, task_signals
from vda5050.topics import HeaderStamper, Topic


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
@given(st.lists(st.integers(0, 50), max_size=5), samples.JSON)
def test_any_parsed_state_maps_or_fails_with_our_error(path: list[int], value: Any) -> None:
    track, doc = tracked()
    try:
        msg = State.from_bytes(json.dumps(samples.mutate(doc, path, value)).encode())
        read_state(msg, "r1", 1.0, track)
        task_signals(msg)
    except VdaError:
        pass
