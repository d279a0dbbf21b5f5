"""Key expressions are built in one place and parse back."""

from __future__ import annotations

import pytest

from schemas import FleetKeys, model_for_key, parse_key
from schemas.errors import SchemaError
from schemas.keys import DEFAULT_CLIENT, client_of
from schemas.robot import PauseReply, PauseRequest, RobotState


def test_keys_follow_the_contract() -> None:
    """Every key sits under antfleet/<fleet>/ with entity ids at a fixed chunk."""
    k = FleetKeys("f1")
    assert k.orders_submit() == "antfleet/f1/orders/submit"
    assert k.order_status("o1") == "antfleet/f1/orders/o1/status"
    assert k.robot_state() == "antfleet/f1/robots/*/state"
    assert k.robot_plan("r2") == "antfleet/f1/robots/r2/plan"
    assert k.all() == "antfleet/f1/**"
    assert k.orders_submit("wms") == "antfleet/f1/orders/submit/wms"
    assert k.orders_cancel("*") == "antfleet/f1/orders/cancel/*"


def test_the_client_comes_from_the_key() -> None:
    """The last chunk of a submit or cancel key is the client; the bare key is the default
    client's; a wildcard, a reserved id or another kind of key names none."""
    k = FleetKeys("f1")
    assert client_of(k.orders_submit("wms")) == "wms"
    assert client_of(k.orders_cancel("ops")) == "ops"
    assert client_of(k.orders_submit()) == DEFAULT_CLIENT
    for none in (k.orders_submit("*"), k.orders_submit("status"), k.robot_state("r1"),
                 "antfleet/f1/orders/submit/a/b", "antfleet/f1/orders/submit/$x"):
        assert client_of(none) is None, none


def test_parse_and_registry() -> None:
    """Concrete keys parse to their kind and carry the registered model."""
    k = FleetKeys()
    p = parse_key(k.robot_state("r1"))
    assert p is not None and p.kind == "robot_state" and p.entity == "r1"
    assert model_for_key(k.robot_state("r1")) is RobotState
    assert model_for_key(k.robot_alive("r1")) is None
    assert parse_key("elsewhere/x") is None
    p = parse_key(k.robot_pause("r1"))
    assert k.robot_pause("r1") == "antfleet/default/robots/r1/pause"
    assert p is not None and p.kind == "robot_pause" and p.entity == "r1"
    assert model_for_key(k.robot_pause("r1")) is PauseRequest


@pytest.mark.parametrize("bad", [b"", b"{}", b'{"paused": "yes"}', b'{"paused": true, "x": 1}',
                                 b"\xff", b"[" * 5000])
def test_a_bad_pause_request_is_refused_naming_the_problem(bad: bytes) -> None:
    """A pause request is strict: `paused` must be a JSON boolean, nothing else is taken."""
    with pytest.raises(SchemaError):
        PauseRequest.from_bytes(bad)
    assert PauseRequest.from_bytes(b'{"paused": false}').paused is False
    assert PauseReply(robot_id="r1", paused=True).paused


@pytest.mark.parametrize("bad", ["a/b", "r*", "", "x y", "$r", "#1", "q?"])
def test_bad_ids_refused(bad: str) -> None:
    """An id that would break key matching is refused, naming it."""
    with pytest.raises(SchemaError, match="not a valid id"):
        FleetKeys().robot_state(bad)
