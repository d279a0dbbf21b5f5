"""Intake through the core: every rejection code, idempotent resubmission, status for each."""

from __future__ import annotations

import json

import pytest

from dispatcher.core import MALFORMED_ORDER_ID, CancelRequested, RobotLost
from schemas.orders import (
    CancelAccepted,
    CancelRequest,
    OrderAccepted,
    OrderRejected,
    OrderState,
    RejectCode,
)
from tests.dispatcher.harness import Harness, fast_fleet, order


def _rejected(h: Harness, payload: bytes) -> OrderRejected:
    r = h.submit_raw(payload)
    assert not r.ok
    return OrderRejected.from_bytes(r.payload)


def test_good_order_is_accepted_and_its_status_published() -> None:
    """An order on known stations with a wide window is accepted at the current fleet time."""
    h = Harness.make(now=10.0)
    res = h.submit(order("o1", ("s01", 0, 300)))
    assert isinstance(res, OrderAccepted) and res.accepted_at == 10.0 and not res.duplicate
    st = h.last_status("o1")
    assert st.state == OrderState.ACCEPTED
    assert st.tasks[0].window.earliest == 10.0 and st.tasks[0].window.latest == 310.0


def test_garbage_bytes_are_malformed_and_published_under_a_placeholder() -> None:
    """Bytes that are not JSON get `malformed`; the status goes out on the placeholder id."""
    h = Harness.make()
    rej = _rejected(h, b"\x00\xffnot json")
    assert rej.code == RejectCode.MALFORMED and rej.order_id is None
    st = h.last_status(MALFORMED_ORDER_ID)
    assert st.state == OrderState.REJECTED and st.code == RejectCode.MALFORMED


def test_wrong_type_names_the_field_and_keeps_the_order_id() -> None:
    """A string where a number belongs is malformed; the message names the field path."""
    h = Harness.make()
    doc = json.loads(order("o2", ("s01", 0, 100)).to_bytes())
    doc["tasks"][0]["window"]["latest"] = "soon"
    rej = _rejected(h, json.dumps(doc).encode())
    assert rej.code == RejectCode.MALFORMED and rej.order_id == "o2"
    assert "tasks.0.window.latest" in rej.message
    assert h.last_status("o2").state == OrderState.REJECTED


def test_huge_payload_is_too_large() -> None:
    """A payload over the Order size limit is refused before parsing."""
    h = Harness.make()
    rej = _rejected(h, b"{" + b" " * (300 * 1024) + b"}")
    assert rej.code == RejectCode.TOO_LARGE and "exceeds the limit" in rej.message


def test_unknown_station() -> None:
    """A station the map does not have is named in the rejection."""
    h = Harness.make()
    rej = _rejected(h, order("o3", ("s01", 0, 100), ("nowhere", 0, 100)).to_bytes())
    assert rej.code == RejectCode.UNKNOWN_STATION and "tasks.1.station" in rej.message
    assert "'nowhere'" in rej.message


def test_unreachable_station_when_no_robot_is_available() -> None:
    """With every robot lost, no station can be reached."""
    h = Harness.make(fast_fleet(2))
    h.all_alive()
    for rid in ("r1", "r2"):
        h.feed(RobotLost(h.now, rid))
    rej = _rejected(h, order("o4", ("s01", 0, 100)).to_bytes())
    assert rej.code == RejectCode.UNREACHABLE_STATION and "'s01'" in rej.message


def test_window_already_past() -> None:
    """An absolute window that closed before now is refused with both times in the message."""
    h = Harness.make(now=50.0)
    rej = _rejected(h, order("o5", ("s01", 0, 20), absolute=True).to_bytes())
    assert rej.code == RejectCode.WINDOW_PAST and "latest 20.000" in rej.message
    assert "50.000" in rej.message


def test_infeasible_window_gives_the_earliest_arrival() -> None:
    """A window closing before any robot can get there says when one could arrive.

    Both times are in the order's own terms (relative to acceptance), not fleet time."""
    h = Harness.make(now=100.0)
    rej = _rejected(h, order("o6", ("s16", 0, 2)).to_bytes())
    assert rej.code == RejectCode.INFEASIBLE_WINDOW
    assert "by latest 2.0 s after acceptance" in rej.message
    arrival = float(rej.message.split("the earliest arrival is ")[1].split()[0])
    assert 10.0 < arrival < 40.0  # s16 is ~16 m from the nearest dock


def test_accept_at_risk_instead_of_infeasible() -> None:
    """With accept_at_risk the same order is accepted and the task listed as at risk."""
    h = Harness.make(fast_fleet(4, accept_at_risk=True))
    res = h.submit(order("o7", ("s16", 0, 2), ("s01", 0, 500)))
    assert isinstance(res, OrderAccepted) and res.at_risk == ["t0"]


def test_same_order_again_is_a_duplicate_accept() -> None:
    """Resubmitting identical content is accepted again with duplicate=True and the first time."""
    h = Harness.make(now=5.0)
    first = h.submit(order("o8", ("s01", 0, 300)))
    h.now = 9.0
    again = h.submit(order("o8", ("s01", 0, 300)))
    assert isinstance(first, OrderAccepted) and isinstance(again, OrderAccepted)
    assert again.duplicate and again.accepted_at == first.accepted_at == 5.0
    assert len(h.core.book) == 1


def test_same_id_different_content_is_duplicate_id() -> None:
    """Reusing an accepted id for other content is refused; the order's own state stands."""
    h = Harness.make()
    h.submit(order("o9", ("s01", 0, 300)))
    rej = _rejected(h, order("o9", ("s02", 0, 300)).to_bytes())
    assert rej.code == RejectCode.DUPLICATE_ID and rej.order_id == "o9"
    st = h.last_status("o9")
    assert st.state == OrderState.ACCEPTED and st.code == RejectCode.DUPLICATE_ID


def test_capacity() -> None:
    """Past max_open_orders a new order is refused with the count and the limit."""
    h = Harness.make(fast_fleet(4, max_open_orders=2))
    h.submit(order("a", ("s01", 0, 300)))
    h.submit(order("b", ("s02", 0, 300)))
    rej = _rejected(h, order("c", ("s03", 0, 300)).to_bytes())
    assert rej.code == RejectCode.CAPACITY and "limit 2" in rej.message


def _cancel(h: Harness, payload: bytes) -> tuple[bool, bytes]:
    h._q += 1
    h.feed(CancelRequested(h.now, h._q, payload))
    r = h.replies[h._q]
    return r.ok, r.payload


def test_cancel_codes() -> None:
    """Cancel: malformed, unknown_order, ok (cancelled), ok again (a retry of a cancel that
    took effect), and already_final for an order that ended otherwise."""
    h = Harness.make()
    ok, data = _cancel(h, b"[]")
    assert not ok and OrderRejected.from_bytes(data).code == RejectCode.MALFORMED
    ok, data = _cancel(h, CancelRequest(order_id="ghost").to_bytes())
    assert not ok and OrderRejected.from_bytes(data).code == RejectCode.UNKNOWN_ORDER
    h.submit(order("oc", ("s01", 0, 300)))
    ok, data = _cancel(h, CancelRequest(order_id="oc").to_bytes())
    assert ok and CancelAccepted.from_bytes(data).state == OrderState.CANCELLED
    assert h.last_status("oc").state == OrderState.CANCELLED
    ok, data = _cancel(h, CancelRequest(order_id="oc").to_bytes())
    assert ok and CancelAccepted.from_bytes(data).state == OrderState.CANCELLED
    h.submit(order("of", ("s01", 0, 30)))
    h.tick(31.0)  # no robot alive: it fails
    ok, data = _cancel(h, CancelRequest(order_id="of").to_bytes())
    rej = OrderRejected.from_bytes(data)
    assert not ok and rej.code == RejectCode.ALREADY_FINAL and "failed" in rej.message


def test_two_hundred_malformed_then_a_good_one() -> None:
    """Many bad submissions each get an error reply; a good order is accepted afterwards."""
    h = Harness.make()
    bad = [b"", b"{", b"null", b"[1,2]", b'{"order_id": 5}', b'{"order_id": "x/y", "tasks": []}',
           b"\xff" * 100, json.dumps({"order_id": "ok", "tasks": [{"task_id": "t"}]}).encode()]
    for i in range(200):
        rej = _rejected(h, bad[i % len(bad)])
        assert rej.code == RejectCode.MALFORMED
    assert isinstance(h.submit(order("good", ("s01", 0, 300))), OrderAccepted)


@pytest.mark.parametrize("mode", ["shortcut", "blend"])
def test_the_feasibility_bound_stays_below_shortcut_legs(mode: str) -> None:
    """With `[roadmap] smoothing = "shortcut"` (or "blend", whose arcs are shorter still and
    need no stop) a robot may drive less than the lattice distance; the intake bound
    (scaled by the lattice's stretch) still never exceeds the driven time of such a leg,
    which the unscaled one does."""
    import math

    from dispatcher.intake import RobotAvailability, TravelTable
    from planner.legs import compute_legs, endpoint_for_station
    from planner.mapgen import generate_warehouse
    from planner.roadmap import build_roadmap
    from schemas.config import Footprint, Kinematics
    from schemas.mapspec import RoadmapSpec, WarehouseMapSpec

    rm = build_roadmap(generate_warehouse(WarehouseMapSpec()), Footprint(),
                       RoadmapSpec(smoothing=mode))
    kin = Kinematics()
    scaled = TravelTable(rm.graph, rm.stations, any_angle=True)
    plain = TravelTable(rm.graph, rm.stations)
    names = sorted(rm.stations)
    over = 0
    for a in names:
        robot = [RobotAvailability("r1", rm.stations[a], 0.0, kin)]
        targets = [endpoint_for_station(rm, b) for b in names]
        for b, leg in zip(names, compute_legs(rm, [endpoint_for_station(rm, a)], targets, kin,
                                              math.pi / 8)[0], strict=True):
            assert leg is not None
            assert scaled.earliest_arrival(b, robot)[0] <= leg.time + 1e-9, (a, b)
            over += plain.earliest_arrival(b, robot)[0] > leg.time + 1e-9
    assert over > 0
