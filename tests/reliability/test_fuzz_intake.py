"""Bad input campaign against a real dispatcher: every payload gets a clear reply, nothing lost."""

from __future__ import annotations

import json
from collections.abc import Iterator

import pytest
from hypothesis import HealthCheck, given, settings

from dispatcher.client import FleetClient, Refused
from schemas.orders import Order, RejectCode
from schemas.transport import SessionSettings
from tests.procs import endpoint, free_port, spawn, stop, wait_for, wait_port
from tests.reliability.strategies import base_order, raw_payloads

pytestmark = pytest.mark.e2e

STATION = "s01"


@pytest.fixture(scope="module")
def dispatcher_bus(tmp_path_factory: pytest.TempPathFactory) -> Iterator[FleetClient]:
    """A real router and dispatcher (built-in fleet, no agents) and a client on them."""
    tmp = tmp_path_factory.mktemp("fuzz")
    port = free_port()
    router = spawn(["router", "--listen", endpoint(port)], tmp / "router.log")
    wait_port(port)
    disp = spawn(["dispatcher", "--connect", endpoint(port), "--journal", str(tmp / "j.db"),
                  "--speed", "10"], tmp / "dispatcher.log")
    try:
        with FleetClient(SessionSettings(connect=(endpoint(port),)), timeout=5.0) as client:
            def up() -> bool:
                try:
                    client.fleet_status(timeout=1.0)
                    return True
                except Exception:  # noqa: BLE001 - still starting
                    return False

            wait_for(up, 30.0, "the dispatcher's fleet/status")
            yield client
    finally:
        assert disp.poll() is None, (tmp / "dispatcher.log").read_text()[-3000:]
        stop(disp)
        stop(router)


@pytest.fixture(scope="module")
def accepted_before(dispatcher_bus: FleetClient) -> Order:
    """An order accepted before the campaign; it must survive it untouched."""
    order = Order.model_validate(base_order("kept-1", STATION))
    assert not dispatcher_bus.submit(order).duplicate
    return order


@settings(max_examples=300, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                 HealthCheck.data_too_large])
@given(payload=raw_payloads(STATION))
def test_every_hostile_payload_gets_a_clear_reply(dispatcher_bus: FleetClient,
                                                  accepted_before: Order,
                                                  payload: bytes) -> None:
    """A reply always comes: accepted (the payload was a valid order) or a coded rejection."""
    try:
        dispatcher_bus.submit_raw(payload)
    except Refused as exc:
        rej = exc.rejection
        assert rej.code in set(RejectCode) and rej.code != RejectCode.INTERNAL, rej
        assert len(rej.message) > 5
        return
    Order.model_validate_json(payload)  # accepted means it really was a valid order


def test_dispatcher_still_serves_and_kept_its_orders(dispatcher_bus: FleetClient,
                                                     accepted_before: Order) -> None:
    """After the campaign a good order is accepted and the earlier one is still known."""
    again = dispatcher_bus.submit(accepted_before)
    assert again.duplicate, "the order accepted before the campaign was lost"
    fresh = Order.model_validate(base_order("after-1", STATION))
    assert not dispatcher_bus.submit(fresh).duplicate
    changed = json.loads(accepted_before.to_bytes())
    changed["tasks"][0]["service_time"] = 2
    with pytest.raises(Refused) as err:
        dispatcher_bus.submit_raw(json.dumps(changed).encode())
    assert err.value.rejection.code == RejectCode.DUPLICATE_ID
