"""Plan -> order: nodes and edges, base and horizon, stitching, replacement after a base change."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from schemas.robot import Plan
from tests.vda5050.conftest import Check
from tests.vda5050.samples import NOW, SETTINGS, Point, line, make_plan
from vda5050.errors import BaseChanged, PlanNotMappable
from vda5050.messages import Order
from vda5050.order_map import (
    OrderTrack,
    action_id,
    base_change,
    granted_base_end,
    new_order,
    node_id,
    replace_order,
    route,
    stitch,
    task_of_action,
)
from vda5050.topics import HeaderStamper, Topic


@pytest.fixture
def stamper() -> HeaderStamper:
    return HeaderStamper("antfleet", "r1")


def test_a_plan_becomes_nodes_and_edges(stamper: HeaderStamper, schema_valid: Check) -> None:
    """One node per stop (holds collapse), edges between, even/odd sequenceIds, valid order."""
    plan = make_plan(line(5, hold_at=[2]), tasks=[("o1", "t1", 3)], revision=4)
    order, track = new_order(plan, len(plan.waypoints) - 1, stamper.stamp(Topic.ORDER, NOW),
                             SETTINGS)
    schema_valid("order", order)
    assert order.orderId == "r1.inc7.4" and order.orderUpdateId == 0
    assert [n.nodeId for n in order.nodes] == [node_id(0.5 * i, 0.0) for i in range(5)]
    assert [n.sequenceId for n in order.nodes] == [0, 2, 4, 6, 8]
    assert [e.sequenceId for e in order.edges] == [1, 3, 5, 7]
    for k, e in enumerate(order.edges):
        assert (e.startNodeId, e.endNodeId) == (order.nodes[k].nodeId, order.nodes[k + 1].nodeId)
    hold = order.nodes[2]
    assert hold.actions[0].actionId == action_id("o1", "t1") == "o1:t1"
    assert (hold.actions[0].actionType, hold.actions[0].blockingType.value) == ("pick", "HARD")
    assert [p.key for p in hold.actions[0].actionParameters or []] == ["stationType", "loadType"]
    assert all(n.nodePosition and n.nodePosition.mapId == "warehouse" for n in order.nodes)
    first = order.nodes[0].nodePosition
    assert first is not None and first.allowedDeviationXY == SETTINGS.start_deviation_xy
    assert order.nodes[1].nodePosition and order.nodes[1].nodePosition.allowedDeviationXY is None
    assert track.decision == 4 and track.base_end == len(plan.waypoints) - 1


def test_node_ids_are_stable_per_position() -> None:
    """Millimetres of the position; -0 and rounding give one id; a revisit the same id."""
    assert node_id(12.5, -3.0) == "n12.500_-3.000"
    assert node_id(-0.0001, 0.0004) == node_id(0.0, 0.0) == "n0.000_0.000"
    plan = make_plan([(0, 0, 0), (1, 0, 0), (0, 0, 0)])
    stops = route(plan)
    assert stops[0].node_id == stops[2].node_id


def test_a_reversed_leg_is_a_backwards_edge(stamper: HeaderStamper, schema_valid: Check) -> None:
    plan = make_plan(line(3), reverse=[2])
    order, _ = new_order(plan, 2, stamper.stamp(Topic.ORDER, NOW), SETTINGS)
    schema_valid("order", order)
    assert order.edges[0].orientation is None
    assert order.edges[1].orientation == math.pi
    assert order.edges[1].orientationType is not None
    assert order.edges[1].orientationType.value == "TANGENTIAL"


def test_only_the_granted_base_is_released(stamper: HeaderStamper, schema_valid: Check) -> None:
    """Released up to the stop holding the base end, the rest horizon, capped in length."""
    plan = make_plan(line(10))
    order, track = new_order(plan, 3, stamper.stamp(Topic.ORDER, NOW),
                             SETTINGS.model_copy(update={"max_horizon_nodes": 4}))
    schema_valid("order", order)
    assert [n.released for n in order.nodes] == [True] * 4 + [False] * 4
    assert [e.released for e in order.edges] == [True] * 3 + [False] * 4
    assert track.decision_node.nodeId == node_id(1.5, 0.0)


def test_one_message_releases_a_bounded_base(stamper: HeaderStamper) -> None:
    """A robot late on a long plan gets the base in slices, stitched one after another."""
    plan = make_plan(line(30))
    capped = SETTINGS.model_copy(update={"max_release_nodes": 10, "max_horizon_nodes": 5})
    order, track = new_order(plan, 29, stamper.stamp(Topic.ORDER, NOW), capped)
    assert sum(n.released for n in order.nodes) == 11 and len(order.nodes) == 16
    upd, track = stitch(track, plan, 29, stamper.stamp(Topic.ORDER, NOW), capped)
    assert [n.sequenceId for n in upd.nodes if n.released] == list(range(20, 42, 2))
    upd, track = stitch(track, plan, 29, stamper.stamp(Topic.ORDER, NOW), capped)
    assert track.base_end == 29 and len(upd.nodes) == 10


def test_drops_are_named_by_the_caller(stamper: HeaderStamper) -> None:
    plan = make_plan(line(4), tasks=[("o1", "t1", 1), ("o1", "t2", 3)])
    order, _ = new_order(plan, 3, stamper.stamp(Topic.ORDER, NOW), SETTINGS,
                         drops={action_id("o1", "t2")})
    assert [a.actionType for n in order.nodes for a in n.actions] == ["pick", "drop"]


def test_service_time_parameter_on_request(stamper: HeaderStamper, schema_valid: Check) -> None:
    plan = make_plan(line(2), tasks=[("o1", "t1", 1)])
    order, _ = new_order(plan, 1, stamper.stamp(Topic.ORDER, NOW),
                         SETTINGS.model_copy(update={"service_time_key": "duration"}))
    schema_valid("order", order)
    params = {p.key: p.value for p in order.nodes[1].actions[0].actionParameters or []}
    assert params["duration"] == 2.0


def test_action_ids_map_back_to_tasks() -> None:
    """`order:task`; `:` is in no antfleet id, so instant actions' ids are not tasks."""
    assert task_of_action(action_id("o-1.x", "t_2")) == ("o-1.x", "t_2")
    for other in ("cancelOrder.3", "a:b:c", ":t", "o:", "o:t t", "o:" + "t" * 65):
        assert task_of_action(other) is None


def test_granted_base_end_stops_at_the_first_hold_not_yet_over() -> None:
    """The robot may drive on to the first stop it may not leave by now + lookahead."""
    plan = make_plan(line(6, hold_at=[3]))  # t: 0 1 2 3, hold until 6, then 7 8
    stops = route(plan)
    assert granted_base_end(plan, 0.0, 0.5) == stops[1].last  # may leave the start at t=0
    assert granted_base_end(plan, 1.6, 0.5) == stops[3].last  # up to the hold
    assert granted_base_end(plan, 5.6, 0.5) == stops[4].last
    assert granted_base_end(plan, 100.0, 0.5) == len(plan.waypoints) - 1


def test_an_unmappable_plan_is_our_error(stamper: HeaderStamper) -> None:
    empty = Plan(robot_id="r1", plan_id="r1.i", revision=0, waypoints=[])
    with pytest.raises(PlanNotMappable):
        new_order(empty, 0, stamper.stamp(Topic.ORDER, NOW), SETTINGS)
    with pytest.raises(PlanNotMappable):
        new_order(make_plan(line(3)), 3, stamper.stamp(Topic.ORDER, NOW), SETTINGS)
    with pytest.raises(PlanNotMappable):
        granted_base_end(empty, 0.0, 1.0)
    with pytest.raises(PlanNotMappable, match="past"):
        new_order(make_plan([(1e300, 0.0, 0.0)]), 0, stamper.stamp(Topic.ORDER, NOW), SETTINGS)


def _released(orders: Sequence[Order]) -> list[tuple[str, int]]:
    """The base as the AGV assembles it: each message's released nodes after the stitch node."""
    base: list[tuple[str, int]] = []
    for i, o in enumerate(orders):
        nodes = [(n.nodeId, n.sequenceId) for n in o.nodes if n.released]
        base += nodes if i == 0 else nodes[1:]
    return base


def _check_stitched(prev: Order, prev_track: OrderTrack, upd: Order) -> None:
    assert upd.orderId == prev.orderId
    assert upd.orderUpdateId == prev.orderUpdateId + 1
    # The stitch node is the previous decision point, sent again exactly as first sent.
    assert upd.nodes[0] == prev_track.decision_node
    seqs = sorted([n.sequenceId for n in upd.nodes] + [e.sequenceId for e in upd.edges])
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    assert all(n.sequenceId % 2 == 0 for n in upd.nodes)
    released = [n.released for n in upd.nodes]
    assert released == sorted(released, reverse=True)  # base first, then horizon


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 30), st.lists(st.integers(0, 29), max_size=4),
       st.lists(st.integers(0, 60), min_size=1, max_size=8))
def test_stitching_grows_the_base(n: int, holds: list[int], ends: list[int]) -> None:
    """Base ends granted over time: each update continues the sequenceIds from the stitch
    node, orderUpdateId counts up, and the base the AGV holds is the plan's route prefix."""
    plan = make_plan(line(n, hold_at=holds))
    stamper = HeaderStamper("antfleet", "r1")
    last = len(plan.waypoints) - 1
    grants = sorted(min(e, last) for e in ends)
    order, track = new_order(plan, grants[0], stamper.stamp(Topic.ORDER, NOW), SETTINGS)
    orders = [order]
    for end in grants[1:]:
        upd, new_track = stitch(track, plan, end, stamper.stamp(Topic.ORDER, NOW), SETTINGS)
        _check_stitched(orders[-1], track, upd)
        assert new_track.decision >= track.decision
        orders.append(upd)
        track = new_track
    stops = route(plan)
    assert _released(orders) == [(s.node_id, 2 * k) for k, s in enumerate(stops)
                                 if k <= track.decision]


def test_every_stitched_update_is_schema_valid(stamper: HeaderStamper,
                                               schema_valid: Check) -> None:
    plan = make_plan(line(12, hold_at=[4, 8]), tasks=[("o1", "t1", 5), ("o2", "t1", 10)])
    order, track = new_order(plan, granted_base_end(plan, 0.0, 1.0),
                             stamper.stamp(Topic.ORDER, NOW), SETTINGS)
    schema_valid("order", order)
    for now in (3.0, 6.5, 9.0, 12.0, 30.0):
        order, track = stitch(track, plan, granted_base_end(plan, now, 1.0),
                              stamper.stamp(Topic.ORDER, NOW), SETTINGS)
        schema_valid("order", order)
    assert order.orderUpdateId == 5 and track.base_end == len(plan.waypoints) - 1


def _revision(plan: Plan, reached: int, tail: Sequence[Point], revision: int,
              tasks: Sequence[tuple[str, str, int]] = ()) -> Plan:
    """What the dispatcher sends next: the old plan from `reached`, then a new tail."""
    kept = [(w.x, w.y, 0.0) for w in plan.waypoints[reached:]]
    dedup: list[Point] = []
    for p in kept:
        if not dedup or dedup[-1][:2] != p[:2]:
            dedup.append(p)
    return make_plan(dedup + list(tail), tasks=tasks, revision=revision,
                     t0=plan.waypoints[reached].t)


def test_a_revision_that_keeps_the_base_is_stitched(stamper: HeaderStamper,
                                                    schema_valid: Check) -> None:
    """A new horizon behind the same base: same orderId, the sequenceIds run on."""
    plan = make_plan(line(8))
    order, track = new_order(plan, 4, stamper.stamp(Topic.ORDER, NOW), SETTINGS)
    new = _revision(make_plan(line(6)), 2, [(2.5, 0.5, 0.0), (2.5, 1.0, 0.0)], revision=9)
    assert base_change(track, new, 3, last_node_sequence_id=4) is None
    upd, t2 = stitch(track, new, 5, stamper.stamp(Topic.ORDER, NOW), SETTINGS,
                     last_node_sequence_id=4)
    schema_valid("order", upd)
    _check_stitched(order, track, upd)
    assert [n.nodeId for n in upd.nodes] == [node_id(2.0, 0), node_id(2.5, 0), node_id(2.5, 0.5),
                                             node_id(2.5, 1.0)]
    assert [n.sequenceId for n in upd.nodes] == [8, 10, 12, 14]
    assert (t2.order_id, t2.revision, t2.nodes[0].sequenceId) == (order.orderId, 9, 4)


@pytest.mark.parametrize("tail, base_end, tasks, why", [
    ([(1.0, 0.5, 0.0)], 2, (), "leaves the released base"),
    ([(1.5, 0.0, 3.0), (2.0, 0.0, 0.0), (2.5, 0.0, 0.0)], 1, (), "holds at"),
    ([(1.5, 0.0, 0.0), (2.0, 0.0, 0.0)], 3, [("o9", "t9", 1)], "actions on released node"),
])
def test_a_changed_base_needs_cancel_and_a_new_order(
        stamper: HeaderStamper, schema_valid: Check, tail: list[Point], base_end: int,
        tasks: list[tuple[str, str, int]], why: str) -> None:
    """Another route, a wait before the decision point or new actions on released nodes:
    stitching refuses, and the replacement is a cancelOrder plus a fresh order."""
    plan = make_plan(line(6))
    order, track = new_order(plan, 4, stamper.stamp(Topic.ORDER, NOW), SETTINGS)
    new = _revision(make_plan(line(3)), 1, tail, revision=3, tasks=tasks)
    reason = base_change(track, new, base_end, last_node_sequence_id=2)
    assert reason is not None and why in reason, reason
    with pytest.raises(BaseChanged, match=why):
        stitch(track, new, base_end, stamper.stamp(Topic.ORDER, NOW), SETTINGS,
               last_node_sequence_id=2)
    cancel, fresh, t2 = replace_order(track, new, base_end, stamper.stamp(Topic.ORDER, NOW),
                                      stamper.stamp(Topic.INSTANT_ACTIONS, NOW), SETTINGS)
    schema_valid("instantActions", cancel)
    schema_valid("order", fresh)
    assert [a.actionType for a in cancel.actions] == ["cancelOrder"]
    assert fresh.orderId == "r1.inc7.3" != order.orderId
    assert (fresh.orderUpdateId, fresh.nodes[0].sequenceId, t2.order_update_id) == (0, 0, 0)


def test_a_plan_granting_less_but_driving_through_the_base_is_stitched(
        stamper: HeaderStamper) -> None:
    """A revision granted only to a node before the released decision point, driving
    through the rest: the base cannot shrink, the AGV arrives no sooner than driving, so
    the update keeps the decision point (and the horizon follows it)."""
    plan = make_plan(line(8))
    _, track = new_order(plan, 4, stamper.stamp(Topic.ORDER, NOW), SETTINGS)
    new = _revision(make_plan(line(3)), 1, line(8)[3:], revision=3)
    assert base_change(track, new, 1, last_node_sequence_id=2) is None
    upd, t2 = stitch(track, new, 1, stamper.stamp(Topic.ORDER, NOW), SETTINGS,
                     last_node_sequence_id=2)
    assert upd.nodes[0].nodeId == node_id(2.0, 0) and not any(n.released for n in upd.nodes[1:])
    assert t2.decision_node.nodeId == node_id(2.0, 0)


def test_a_plan_starting_off_the_base_is_a_change(stamper: HeaderStamper) -> None:
    _, track = new_order(make_plan(line(6)), 4, stamper.stamp(Topic.ORDER, NOW), SETTINGS)
    far = make_plan(line(4, y=5.0), revision=2)
    reason = base_change(track, far, 2)
    assert reason is not None and "not on the released base" in reason


def test_a_shorter_plan_ending_inside_the_base_is_a_change(stamper: HeaderStamper) -> None:
    _, track = new_order(make_plan(line(6)), 5, stamper.stamp(Topic.ORDER, NOW), SETTINGS)
    short = make_plan(line(3), revision=2)
    reason = base_change(track, short, 2)
    assert reason is not None and "ends at" in reason


def test_a_loop_in_the_base_is_told_apart_by_the_last_node(stamper: HeaderStamper) -> None:
    """a b a b released; a new plan from the second `a` continues after the decision point."""
    loop = [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0)]
    plan = make_plan(loop)
    _, track = new_order(plan, 3, stamper.stamp(Topic.ORDER, NOW), SETTINGS)
    new = make_plan([(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (1.0, 1.0, 0.0)], revision=5)
    # Standing at the first `a`, the AGV would drive a b a b before c: the base changed.
    assert base_change(track, new, 1, last_node_sequence_id=0) is not None
    upd, _ = stitch(track, new, 2, stamper.stamp(Topic.ORDER, NOW), SETTINGS,
                    last_node_sequence_id=4)
    assert [(n.nodeId, n.sequenceId) for n in upd.nodes] == [(node_id(1, 0), 6),
                                                              (node_id(1, 1), 8)]


def test_orders_dump_as_compact_json_without_nulls(stamper: HeaderStamper) -> None:
    order, _ = new_order(make_plan(line(3)), 1, stamper.stamp(Topic.ORDER, NOW), SETTINGS)
    text = order.to_bytes().decode()
    assert "null" not in text and ": " not in text
    assert Order.from_bytes(text.encode()) == order
    assert json.loads(text)["nodes"][0]["sequenceId"] == 0


STEPS = st.lists(st.tuples(st.sampled_from([(0.5, 0.0), (-0.5, 0.0), (0.0, 0.5), (0.0, -0.5)]),
                           st.sampled_from([0.0, 0.0, 2.0])), min_size=1, max_size=25)


@settings(max_examples=30, deadline=None)
@given(steps=STEPS, data=st.data())
def test_random_plans_give_valid_orders(steps: list[tuple[tuple[float, float], float]],
                                        data: st.DataObject, schema_valid: Check) -> None:
    """Walks on a lattice with holds, tasks and reversed legs: every order and update is
    schema-valid, an edge is released exactly when its end node is, and no released
    element follows an unreleased one (6.6.1)."""
    points: list[Point] = [(0.0, 0.0, 0.0)]
    for (dx, dy), hold in steps:
        points.append((points[-1][0] + dx, points[-1][1] + dy, hold))
    n_wp = len(make_plan(points).waypoints)
    task_wps = data.draw(st.lists(st.integers(0, n_wp - 1), max_size=4, unique=True))
    reverse = data.draw(st.lists(st.integers(1, len(points) - 1), max_size=3))
    plan = make_plan(points, tasks=[("o1", f"t{w}", w) for w in task_wps], reverse=reverse)
    stamper = HeaderStamper("antfleet", "r1")
    ends = sorted(data.draw(st.lists(st.integers(0, n_wp - 1), min_size=1, max_size=4)))
    order, track = new_order(plan, ends[0], stamper.stamp(Topic.ORDER, NOW), SETTINGS)
    orders = [order]
    for end in ends[1:]:
        order, track = stitch(track, plan, end, stamper.stamp(Topic.ORDER, NOW), SETTINGS)
        orders.append(order)
    for o in orders:
        schema_valid("order", o)
        released = [n.released for n in o.nodes]
        assert released == sorted(released, reverse=True)
        by_id = {n.sequenceId: n.released for n in o.nodes}
        assert all(e.released == by_id[e.sequenceId + 1] for e in o.edges)
    held = {n.sequenceId: [a.actionId for a in n.actions] for o in orders for n in o.nodes}
    assert sorted(a for ids in held.values() for a in ids) == sorted(f"o1:t{w}"
                                                                     for w in task_wps)


def test_a_plan_from_a_lead_point_on_a_released_edge_is_stitched(
        stamper: HeaderStamper, schema_valid: Check) -> None:
    """A moving robot's replan starts at a lead point ahead of it, between two released
    nodes: aligned from the edge's start, it is an update, not a cancel; twice in a row
    too (the robot still on that edge), and from an edge a little ahead of the AGV's last
    node. Off the edge, onto another node, or too far ahead, it is not."""
    plan = make_plan(line(8))
    order, track = new_order(plan, 5, stamper.stamp(Topic.ORDER, NOW), SETTINGS)
    # The AGV passed x = 1.0 (node 2, sequenceId 4) and drives to 1.5.
    lead = make_plan([(1.2, 0.0, 0.0), *line(8)[3:]], revision=4)
    assert base_change(track, lead, 4, last_node_sequence_id=4) is None
    upd, t2 = stitch(track, lead, 5, stamper.stamp(Topic.ORDER, NOW), SETTINGS,
                     last_node_sequence_id=4)
    schema_valid("order", upd)
    _check_stitched(order, track, upd)
    assert (upd.orderId, upd.orderUpdateId) == (order.orderId, 1)
    assert [(n.nodeId, n.sequenceId) for n in upd.nodes] == [
        (node_id(2.5, 0), 10), (node_id(3.0, 0), 12), (node_id(3.5, 0), 14)]
    # The track keeps the edge's start node for the lead point (at its position), so the
    # same plan stitches on as its holds pass.
    assert (t2.nodes[0].nodeId, t2.stops[0].node_id, t2.stops[0].x, t2.stops[0].first) == (
        node_id(1.0, 0), node_id(1.0, 0), 1.0, 0)
    assert base_change(t2, lead, 5, last_node_sequence_id=4) is None
    again = make_plan([(1.4, 0.0, 0.0), *line(8)[3:]], revision=5)
    assert base_change(t2, again, 5, last_node_sequence_id=4) is None
    off = make_plan([(1.2, 0.2, 0.0), *line(8)[3:]], revision=6)
    assert "not on the released base" in str(base_change(t2, off, 4, last_node_sequence_id=4))
    skip = make_plan([(1.2, 0.0, 0.0), *line(8)[4:]], revision=7)
    assert base_change(t2, skip, 4, last_node_sequence_id=4) is not None
    # Ahead of the AGV (the dispatcher extrapolates): within AHEAD_M along the base, yes.
    ahead = make_plan([(2.2, 0.0, 0.0), *line(8)[5:]], revision=8)
    assert base_change(t2, ahead, 3, last_node_sequence_id=4) is None
    far = make_plan([(3.2, 0.0, 0.0), *line(8)[7:]], revision=9)
    assert base_change(t2, far, 1, last_node_sequence_id=4) is not None


def test_removed_work_names_the_unended_task_actions_a_plan_drops(
        stamper: HeaderStamper) -> None:
    """Base or horizon alike; an action the AGV ended is no removed work."""
    from vda5050.order_map import removed_work

    plan = make_plan(line(6), tasks=[("o1", "a", 1), ("o1", "b", 4), ("o2", "c", 5)])
    _, track = new_order(plan, 2, stamper.stamp(Topic.ORDER, NOW), SETTINGS)
    keep_c = plan.model_copy(update={"revision": 1, "tasks": plan.tasks[2:]})
    assert removed_work(track, keep_c) == ["o1:a", "o1:b"]
    assert removed_work(track, keep_c, ended={"o1:a"}) == ["o1:b"]
    assert removed_work(track, plan) == []
