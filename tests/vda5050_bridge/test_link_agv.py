"""The bridge's per-robot link and the simulated AGV, wired together in memory (no MQTT)."""

from __future__ import annotations

from typing import Any

import pytest

from schemas.config import RobotConfig
from schemas.robot import DoneAck, RobotMode
from tests.vda5050.conftest import Check
from tests.vda5050.samples import NOW, line, make_plan
from tests.vda5050_bridge.conftest import slower
from vda5050.messages.instant_actions import InstantActions
from vda5050.messages.order import Order
from vda5050.messages.state import ActionStatus, State
from vda5050.order_map import OrderSettings
from vda5050.topics import Topic
from vda5050_bridge.agv import SimAgv
from vda5050_bridge.link import Outgoing, RobotLink

SETTINGS = OrderSettings(map_id="warehouse", service_time_key="duration")


ROBOT = RobotConfig(robot_id="r1", start="dock1")


def _pair(admit: bool = True) -> tuple[RobotLink, SimAgv]:
    """A link and its AGV; `admit`: the AGV's factsheet already read (it fits)."""
    link = RobotLink(ROBOT, SETTINGS, lookahead_s=2.0, incarnation="inc")
    agv = SimAgv(ROBOT, "warehouse", 0.0, 0.0, 0.0, 0.0)
    if admit:
        assert link.on_factsheet(agv.factsheet(NOW).to_bytes(), NOW) == (
            [], "factsheet fits the fleet")
    return link, agv


def _deliver(agv: SimAgv, out: list[Outgoing], t: float) -> None:
    for o in out:
        if o.topic is Topic.ORDER:
            assert isinstance(o.message, Order)
            assert agv.on_order(o.message), agv.errors
        else:
            assert isinstance(o.message, InstantActions)
            agv.on_instant(o.message, t)


def _run(link: RobotLink, agv: SimAgv, until: float, sent: list[Any],
         step: float = 0.1) -> list[Any]:
    readings = []
    t = 0.0
    while t <= until:
        agv.tick(t)
        out = link.tick(t, NOW)
        sent += out
        _deliver(agv, out, t)
        agv.tick(t)
        reading = link.on_state(agv.state(t, NOW).to_bytes(), t, NOW)
        sent += reading.send
        _deliver(agv, reading.send, t)
        readings.append(reading)
        t += step
    return readings


def test_a_plan_is_driven_and_its_task_done_once(schema_valid: Check) -> None:
    """The AGV drives the released base, the base grows past the hold, the pick finishes
    once, and the bridge lists it in RobotState.done until a plan acknowledges it."""
    link, agv = _pair()
    plan = make_plan(line(6, hold_at=[2]), tasks=[("o1", "t1", 5)])
    out, events, lines = link.on_plan(plan.to_bytes(), 0.0, NOW)
    assert not events and not lines and [o.topic for o in out] == [Topic.ORDER]
    sent = list(out)
    _deliver(agv, out, 0.0)
    readings = _run(link, agv, 20.0, sent)
    for o in sent:
        schema_valid(o.topic.value, o.message)
    schema_valid("state", agv.state(20.0, NOW))
    assert len([o for o in sent if o.topic is Topic.ORDER]) >= 2  # stitched as holds pass
    done_events = [e for r in readings for e in r.events if e.kind.value == "task_done"]
    assert [(e.order_id, e.task_id) for e in done_events] == [("o1", "t1")]
    last = readings[-1].state
    assert last is not None and last.mode is RobotMode.IDLE
    assert [(d.order_id, d.task_id, d.seq) for d in last.done] == [("o1", "t1", 1)]
    assert abs(last.pose.x - 2.5) < 1e-6
    acked = plan.model_copy(update={"revision": 1, "done_ack": DoneAck(incarnation="inc",
                                                                       seq=1)})
    link.on_plan(acked.to_bytes(), 21.0, NOW)
    after = link.on_state(agv.state(21.0, NOW).to_bytes(), 21.0).state
    assert after is not None and after.done == [] and after.done_seq == 1


def test_a_changed_route_cancels_and_replaces(schema_valid: Check) -> None:
    """A revision that leaves the released base: cancelOrder, then a new order the AGV takes."""
    link, agv = _pair()
    out, _, _ = link.on_plan(make_plan(line(4), tasks=[("o1", "t1", 3)]).to_bytes(), 0.0, NOW)
    _deliver(agv, out, 0.0)
    agv.tick(0.3)
    link.on_state(agv.state(0.3, NOW).to_bytes(), 0.3)
    other = make_plan([(0.0, 0.0, 0.0), (0.0, 0.5, 0.0)], revision=1)
    out, _, _ = link.on_plan(other.to_bytes(), 0.3, NOW)
    assert [o.topic for o in out] == [Topic.INSTANT_ACTIONS]
    assert link.on_state(agv.state(0.3, NOW).to_bytes(), 0.3, NOW).send == []  # not yet
    _deliver(agv, out, 0.3)
    st = agv.state(0.3, NOW)
    pick = next(a for a in st.actionStates if a.actionType == "pick")
    assert pick.actionStatus is ActionStatus.FAILED  # cancelled with its order
    reading = link.on_state(st.to_bytes(), 0.3, NOW)
    assert reading.events == []  # a cancelled order's FAILED actions are no fault
    assert [o.topic for o in reading.send] == [Topic.ORDER]  # the cancel ended: the order
    for o in out + reading.send:
        schema_valid(o.topic.value, o.message)
    _deliver(agv, reading.send, 0.3)
    assert agv.order_id == "r1.inc7.1"


def test_junk_and_foreign_states_never_raise() -> None:
    """Undecodable bytes and a payload naming another AGV are logged, not mapped."""
    link, agv = _pair()
    assert link.on_state(b"\xff{", 0.0).log
    other = agv.state(0.0, NOW).model_copy(update={"serialNumber": "r2"})
    r = link.on_state(State.model_validate(other.model_dump()).to_bytes(), 0.0)
    assert r.state is None and "ignored" in r.log[0]
    assert link.on_connection(b"[]", NOW)[0] == [] and not link.alive


def test_config_gives_each_robot_a_unique_vda_identity() -> None:
    """robots.vda5050 defaults to antfleet/<robot id>; a bad serial or a repeated pair is
    refused naming the field."""
    import pytest
    from pydantic import ValidationError

    from schemas.config import FleetConfig, VdaIdentity

    r1 = RobotConfig(robot_id="r1", start="dock1")
    assert r1.vda_identity() == ("antfleet", "r1")
    kit = RobotConfig(robot_id="r2", start="dock2",
                      vda5050=VdaIdentity(manufacturer="KIT", serial_number="0001"))
    assert kit.vda_identity() == ("KIT", "0001")
    with pytest.raises(ValidationError, match="serial_number"):
        VdaIdentity(serial_number="a/b")
    with pytest.raises(ValidationError, match="manufacturer"):
        VdaIdentity(manufacturer="x+y")
    twin = RobotConfig(robot_id="r3", start="dock3", vda5050=VdaIdentity(serial_number="r1"))
    with pytest.raises(ValidationError, match="vda5050"):
        FleetConfig(robots=[r1, twin])


def test_an_agv_back_without_its_order_gets_it_again() -> None:
    """An AGV restarted (or an order lost while it was away) comes back ONLINE without our
    order: its first state makes the bridge send the plan again as a new order."""
    from vda5050.connection_map import connection
    from vda5050.messages.connection import ConnectionState

    link, agv = _pair()
    hdr = agv.stamper.stamp(Topic.CONNECTION, NOW)
    link.on_connection(connection(hdr, ConnectionState.ONLINE).to_bytes(), NOW)
    assert link.live
    link.on_plan(make_plan(line(4), tasks=[("o1", "t1", 3)]).to_bytes(), 0.0, NOW)  # lost
    hdr = agv.stamper.stamp(Topic.CONNECTION, NOW)
    link.on_connection(connection(hdr, ConnectionState.CONNECTIONBROKEN).to_bytes(), NOW)
    assert not link.live
    fresh = _pair()[1]
    hdr = fresh.stamper.stamp(Topic.CONNECTION, NOW)
    assert link.on_connection(connection(hdr, ConnectionState.ONLINE).to_bytes(), NOW)[0] == []
    assert link.live
    reading = link.on_state(fresh.state(1.0, NOW).to_bytes(), 1.0, NOW)
    assert [o.topic for o in reading.send] == [Topic.ORDER], reading.log
    _deliver(fresh, reading.send, 1.0)
    assert fresh.order_id == "r1.inc7.0"
    assert link.on_state(fresh.state(1.1, NOW).to_bytes(), 1.1, NOW).send == []


def test_a_stitch_after_a_finished_order_keeps_the_next_replacement_a_cancel() -> None:
    """The AGV finished its order, an update gives it nodes again, then a base change: the
    bridge must cancel first (it may not trust the stale 'finished'), and the AGV takes it."""
    link, agv = _pair()
    out, _, _ = link.on_plan(make_plan(line(2)).to_bytes(), 0.0, NOW)
    _deliver(agv, out, 0.0)
    readings = _run(link, agv, 5.0, [])
    assert link.order_finished, readings[-1].log
    more = make_plan(line(5), revision=1, t0=0.0)
    out, _, _ = link.on_plan(more.to_bytes(), 5.0, NOW)
    assert [o.topic for o in out] == [Topic.ORDER]  # stitched on
    _deliver(agv, out, 5.0)
    other = make_plan([(0.5, 0.0, 0.0), (0.5, 0.5, 0.0)], revision=2)
    out, _, _ = link.on_plan(other.to_bytes(), 5.0, NOW)
    assert [o.topic for o in out] == [Topic.INSTANT_ACTIONS]
    _deliver(agv, out, 5.0)
    out = link.on_state(agv.state(5.0, NOW).to_bytes(), 5.0, NOW).send
    assert [o.topic for o in out] == [Topic.ORDER]
    _deliver(agv, out, 5.0)
    assert agv.order_id == "r1.inc7.2"


def test_a_deposed_dispatchers_plan_is_dropped() -> None:
    """The bridge keeps the agents' rule: after epoch 4, an epoch-3 plan sends nothing."""
    link, _ = _pair()
    out, _, _ = link.on_plan(make_plan(line(4)).model_copy(update={"epoch": 4}).to_bytes(),
                             0.0, NOW)
    assert out
    old = make_plan(line(2)).model_copy(update={"plan_id": "other", "epoch": 3})
    out, events, lines = link.on_plan(old.to_bytes(), 0.5, NOW)
    assert out == [] and events == [] and "epoch 3" in lines[0]


def _until(link: RobotLink, agv: SimAgv, t: float, done: Any, sent: list[Any],
           step: float = 0.1, limit: float = 30.0) -> float:
    """Drive the pair from fleet time `t` until `done(agv)`; returns the time reached."""
    while not done(agv):
        assert t < limit, "the AGV never got there"
        t += step
        _run_from(link, agv, t, sent)
    return t


def _run_from(link: RobotLink, agv: SimAgv, t: float, sent: list[Any]) -> None:
    agv.tick(t)
    out = link.tick(t, NOW)
    sent += out
    _deliver(agv, out, t)
    agv.tick(t)
    reading = link.on_state(agv.state(t, NOW).to_bytes(), t, NOW)
    sent += reading.send
    _deliver(agv, reading.send, t)


def _status(agv: SimAgv, action: str) -> ActionStatus | None:
    st = agv.actions.get(action)
    return st.actionStatus if st is not None else None


@pytest.mark.parametrize("where", ["horizon", "serving"])
def test_a_dropped_task_reaches_the_agv_as_cancel_order(where: str,
                                                        schema_valid: Check) -> None:
    """A revision that only drops a task, on the horizon or being served (the base is
    unchanged, so stitching would fit): cancelOrder first (6.6.3), the pick FAILED (no
    fault on the bus), then the new order, which the AGV takes."""
    from vda5050.order_map import base_change, granted_base_end

    link, agv = _pair()
    # Waypoints: 0 1 2 2' 3 4 5 6 7 (a hold at point 2); the base ends at the hold.
    at = 8 if where == "horizon" else 3
    plan = make_plan(line(8, hold_at=[2]), tasks=[("o1", "t1", at)])
    out, _, _ = link.on_plan(plan.to_bytes(), 0.0, NOW)
    sent = list(out)
    _deliver(agv, out, 0.0)
    want = ActionStatus.WAITING if where == "horizon" else ActionStatus.RUNNING
    t = _until(link, agv, 0.0, lambda a: _status(a, "o1:t1") is want and not a.run, sent)
    dropped = plan.model_copy(update={"revision": 1, "tasks": []})
    assert link.track is not None
    assert base_change(link.track, dropped, granted_base_end(dropped, t, 2.0),
                       link.last_seq) is None  # the base alone would let it be stitched
    out, events, log = link.on_plan(dropped.to_bytes(), t, NOW)
    assert [o.topic for o in out] == [Topic.INSTANT_ACTIONS], log
    assert isinstance(out[0].message, InstantActions)
    assert [a.actionType for a in out[0].message.actions] == ["cancelOrder"]
    assert "drops o1:t1" in log[0]
    _deliver(agv, out, t)
    assert _status(agv, "o1:t1") is ActionStatus.FAILED
    cancel_id = out[0].message.actions[0].actionId
    assert _status(agv, cancel_id) is ActionStatus.FINISHED
    reading = link.on_state(agv.state(t, NOW).to_bytes(), t, NOW)
    assert reading.events == [] and [o.topic for o in reading.send] == [Topic.ORDER]
    for o in out + reading.send:
        schema_valid(o.topic.value, o.message)
    _deliver(agv, reading.send, t)
    assert agv.order_id == "r1.inc7.1" and not events


def test_a_factsheet_admits_or_refuses_the_agv() -> None:
    """ONLINE without a factsheet: factsheetRequest, no token, plans held, states give
    nothing. A factsheet below the config refuses it, naming the field; one that fits
    admits it and its next state gets the held plan. A factsheet that stops fitting
    cancels its order."""
    from vda5050.connection_map import connection
    from vda5050.messages.connection import ConnectionState

    link, agv = _pair(admit=False)
    hdr = agv.stamper.stamp(Topic.CONNECTION, NOW)
    out, line_ = link.on_connection(connection(hdr, ConnectionState.ONLINE).to_bytes(), NOW)
    assert "factsheetRequest sent" in line_ and not link.live
    _deliver(agv, out, 0.0)
    assert agv.want_factsheet
    out, _, log = link.on_plan(make_plan(line(4), tasks=[("o1", "t1", 3)]).to_bytes(), 0.0,
                               NOW)
    assert out == [] and "held" in log[0]
    assert link.on_state(agv.state(0.1, NOW).to_bytes(), 0.1, NOW).state is None
    slow = slower(agv.factsheet(NOW), 0.5)
    out, line_ = link.on_factsheet(slow.to_bytes(), NOW)
    assert line_ == ("refused: factsheet physicalParameters.speedMax 0.5 m/s below the "
                     "fleet's 1 m/s") and out == [] and not link.live
    out, line_ = link.on_factsheet(agv.factsheet(NOW).to_bytes(), NOW)
    assert line_ == "factsheet fits the fleet" and link.live
    reading = link.on_state(agv.state(0.2, NOW).to_bytes(), 0.2, NOW)
    assert [o.topic for o in reading.send] == [Topic.ORDER] and reading.state is not None
    _deliver(agv, reading.send, 0.2)
    out, line_ = link.on_factsheet(slow.to_bytes(), NOW)
    assert [o.topic for o in out] == [Topic.INSTANT_ACTIONS] and not link.live
    _deliver(agv, out, 0.3)
    assert _status(agv, "o1:t1") is ActionStatus.FAILED


def test_a_lost_cancel_is_sent_again() -> None:
    """A cancelOrder the AGV never lists (lost while it was away) goes again after
    CANCEL_RETRY_S wall; the new order waits for it to end."""
    from datetime import timedelta

    from vda5050_bridge.link import CANCEL_RETRY_S

    link, agv = _pair()
    out, _, _ = link.on_plan(make_plan(line(4), tasks=[("o1", "t1", 3)]).to_bytes(), 0.0, NOW)
    _deliver(agv, out, 0.0)
    agv.tick(0.3)
    link.on_state(agv.state(0.3, NOW).to_bytes(), 0.3, NOW)
    out, _, _ = link.on_plan(make_plan([(0.0, 0.0, 0.0), (0.0, 0.5, 0.0)], revision=1)
                             .to_bytes(), 0.3, NOW)
    assert [o.topic for o in out] == [Topic.INSTANT_ACTIONS]  # lost: not delivered
    soon = NOW + timedelta(seconds=CANCEL_RETRY_S / 2)
    assert link.on_state(agv.state(0.4, soon).to_bytes(), 0.4, soon).send == []
    later = NOW + timedelta(seconds=CANCEL_RETRY_S + 0.5)
    again = link.on_state(agv.state(0.5, later).to_bytes(), 0.5, later).send
    assert [o.topic for o in again] == [Topic.INSTANT_ACTIONS]
    _deliver(agv, again, 0.5)
    out = link.on_state(agv.state(0.6, later).to_bytes(), 0.6, later).send
    assert [o.topic for o in out] == [Topic.ORDER]
    _deliver(agv, out, 0.6)
    assert agv.order_id == "r1.inc7.1"


def test_a_replan_from_a_lead_point_while_driving_is_an_update() -> None:
    """The dispatcher's replan of a moving robot starts 0.4 m ahead of it, between two
    nodes: the bridge stitches it (same orderId, no cancelOrder, the AGV keeps driving),
    keeps growing the base as the holds pass, and the task is done once."""
    link, agv = _pair()
    pts = line(10, hold_at=[7])
    out, _, _ = link.on_plan(make_plan(pts, tasks=[("o1", "t1", 9)]).to_bytes(), 0.0, NOW)
    sent = list(out)
    _deliver(agv, out, 0.0)
    t = _until(link, agv, 0.0, lambda a: a.run is not None and a.pose(a.t)[0] > 0.8, sent)
    x = agv.pose(t)[0] + 0.4
    ahead = [p for p in pts if p[0] > x + 0.01]
    lead = make_plan([(x, 0.0, 0.0), *ahead], revision=1, t0=t,
                     tasks=[("o1", "t1", len(ahead) + 1)])
    out, _, log = link.on_plan(lead.to_bytes(), t, NOW)
    assert [o.topic for o in out] == [Topic.ORDER], log
    assert isinstance(out[0].message, Order) and out[0].message.orderId == "r1.inc7.0"
    _deliver(agv, out, t)
    _until(link, agv, t, lambda a: a.actions.get("o1:t1") is not None
           and a.actions["o1:t1"].actionStatus is ActionStatus.FINISHED, sent)
    assert not [o for o in sent if o.topic is Topic.INSTANT_ACTIONS]
    assert {o.message.orderId for o in sent if isinstance(o.message, Order)} == {"r1.inc7.0"}
    assert list(link.completions.finished) == [("o1", "t1")]


def test_an_operator_pause_is_start_pause_and_the_agv_reports_it(schema_valid: Check) -> None:
    """pause -> startPause (HARD), resume -> stopPause (NONE), both schema-valid; the AGV
    stops at its next node and holds, its `paused` maps to the bus state (mode waiting,
    `paused`), and after stopPause its task is done once. An AGV away gets nothing."""
    from vda5050.connection_map import connection
    from vda5050.messages.connection import ConnectionState

    link, agv = _pair()
    out, why = link.pause(True, NOW)
    assert out == [] and why is not None and "'r1'" in why and "not online" in why
    hdr = agv.stamper.stamp(Topic.CONNECTION, NOW)
    link.on_connection(connection(hdr, ConnectionState.ONLINE).to_bytes(), NOW)
    out, _, _ = link.on_plan(make_plan(line(8), tasks=[("o1", "t1", 7)]).to_bytes(), 0.0, NOW)
    sent: list[Any] = list(out)
    _deliver(agv, out, 0.0)
    t = _until(link, agv, 0.0, lambda a: a.x > 0.6, sent)
    pause, why = link.pause(True, NOW)
    assert why is None and [o.topic for o in pause] == [Topic.INSTANT_ACTIONS]
    assert isinstance(msg := pause[0].message, InstantActions)
    assert [(a.actionType, a.blockingType.value) for a in msg.actions] == [("startPause", "HARD")]
    _deliver(agv, pause, t)
    t = _until(link, agv, t, lambda a: a.run is None, sent)
    held_x, states = agv.x, []
    for _ in range(50):  # 5 fleet s paused
        t += 0.1
        _run_from(link, agv, t, sent)
        states.append(link.on_state(agv.state(t, NOW).to_bytes(), t, NOW).state)
    assert agv.x == held_x < 3.0 and all(
        s is not None and s.paused and s.mode is RobotMode.WAITING and s.speed == 0.0
        for s in states)
    resume, why = link.pause(False, NOW)
    assert why is None and isinstance(msg := resume[0].message, InstantActions)
    assert [(a.actionType, a.blockingType.value) for a in msg.actions] == [("stopPause", "NONE")]
    _deliver(agv, resume, t)
    t = _until(link, agv, t, lambda a: link.completions.seq >= 1, sent, limit=40.0)
    t = _until(link, agv, t, lambda a: a.run is None and a.service is None, sent, limit=45.0)
    assert [(d.order_id, d.task_id) for d in link.completions.listed] == [("o1", "t1")]
    for o in [*sent, *pause, *resume]:
        schema_valid(o.topic.value, o.message)
    last = link.on_state(agv.state(t, NOW).to_bytes(), t, NOW).state
    assert last is not None and not last.paused and last.pose.x == pytest.approx(3.5)
