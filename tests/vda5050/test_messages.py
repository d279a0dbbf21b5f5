"""The message models against the spec's examples, the official schemas and junk input."""

from __future__ import annotations

import json
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.vda5050 import samples
from tests.vda5050.conftest import Check
from vda5050.errors import VdaDecodeError, VdaError
from vda5050.messages import ActionStatus, Decodable, Order, State
from vda5050.parse import MODELS, parse, parse_message
from vda5050.topics import Topic

MODEL = {t.value: m for t, m in MODELS.items()}


@pytest.mark.parametrize("name", sorted(samples.ALL))
def test_spec_samples_are_schema_valid_and_parse(name: str, schema_valid: Check) -> None:
    """Each sample is valid for the official schema, parses, and dumps back schema-valid."""
    doc = samples.ALL[name]()
    schema_valid(name, doc)
    msg = parse(MODEL[name], json.dumps(doc).encode())
    schema_valid(name, json.loads(msg.to_bytes()))


def test_the_order_update_of_figure_6_parses(schema_valid: Check) -> None:
    """Figure 6's update: stitched at g (sequenceId 4), orderUpdateId 1."""
    doc = samples.order_update()
    schema_valid("order", doc)
    upd = Order.from_bytes(json.dumps(doc).encode())
    assert (upd.nodes[0].nodeId, upd.nodes[0].sequenceId, upd.orderUpdateId) == ("g", 4, 1)


def test_a_round_trip_keeps_every_field() -> None:
    """Model -> JSON -> model is the identity, optional fields included."""
    for name, make in samples.ALL.items():
        msg = parse(MODEL[name], json.dumps(make()).encode())
        assert type(msg).from_bytes(msg.to_bytes()) == msg


def test_paused_action_status_is_accepted() -> None:
    """PAUSED is in the spec's actionStatus enum (6.10.6), though state.schema lacks it."""
    doc = samples.state()
    doc["actionStates"][0]["actionStatus"] = "PAUSED"
    assert State.from_bytes(json.dumps(doc).encode()).actionStates[0].actionStatus is (
        ActionStatus.PAUSED)


def test_vendor_fields_are_ignored() -> None:
    """The schemas allow extra properties; a vendor's own field does not refuse a state."""
    doc = samples.state()
    doc["vendorTemperature"] = 41.5
    doc["agvPosition"]["vendorFloor"] = "B"
    assert State.from_bytes(json.dumps(doc).encode()).agvPosition is not None


@pytest.mark.parametrize("path, value, where", [
    (("batteryState", "charging"), "yes", "batteryState.charging"),
    (("nodeStates", 0, "sequenceId"), -1, "nodeStates.0.sequenceId"),
    (("headerId",), 2**32, "headerId"),
    (("agvPosition", "x"), "1.0", "agvPosition.x"),
    (("safetyState", "eStop"), "PANIC", "safetyState.eStop"),
    (("orderUpdateId",), 1.5, "orderUpdateId"),
    (("timestamp",), "yesterday", "timestamp"),
])
def test_a_bad_field_is_named(path: tuple[Any, ...], value: Any, where: str) -> None:
    """The error names the field's path and shows the value."""
    doc = samples.state()
    node: Any = doc
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value
    with pytest.raises(VdaDecodeError) as err:
        State.from_bytes(json.dumps(doc).encode())
    assert any(line.startswith(where + ":") for line in err.value.problems), err.value.problems


def test_a_missing_field_is_named() -> None:
    doc = samples.state()
    del doc["batteryState"]["batteryCharge"]
    with pytest.raises(VdaDecodeError, match=r"batteryState\.batteryCharge: Field required"):
        State.from_bytes(json.dumps(doc).encode())


def test_size_is_checked_before_parsing() -> None:
    """A payload over the limit is refused unread."""
    with pytest.raises(VdaDecodeError, match="exceed the limit"):
        State.from_bytes(b" " * (State.max_payload_bytes + 1))


def test_visualization_is_not_modelled() -> None:
    with pytest.raises(VdaError, match="visualization"):
        parse_message(Topic.VISUALIZATION, b"{}")


@pytest.mark.parametrize("payload", [
    b"", b"{", b"null", b"[]", b'"x"', b"\xff\xfe", b"NaN", b'{"headerId": 1e999}',
    b"[" * 100_000, b'{"a":' * 50_000, b'{"headerId": NaN}',
])
def test_malformed_payloads_are_our_error(payload: bytes) -> None:
    """Truncated, non-UTF-8, deeply nested or non-finite JSON: a VdaDecodeError each."""
    for model in MODELS.values():
        with pytest.raises(VdaDecodeError):
            model.from_bytes(payload)


@settings(max_examples=150, deadline=None)
@given(st.binary(max_size=512))
def test_junk_bytes_never_raise_anything_else(payload: bytes) -> None:
    for model in MODELS.values():
        try:
            model.from_bytes(payload)
        except VdaError:
            pass


@settings(max_examples=100, deadline=None)
@given(st.sampled_from(sorted(samples.ALL)), st.lists(st.integers(0, 50), max_size=5), samples.JSON)
def test_mutated_messages_parse_or_fail_with_our_error(name: str, path: list[int],
                                                       value: Any) -> None:
    """A valid message with any value anywhere: it parses, or the error is ours."""
    doc = samples.mutate(samples.ALL[name](), path, value)
    try:
        payload = json.dumps(doc).encode()
    except ValueError:
        return
    try:
        msg = MODEL[name].from_bytes(payload)
    except VdaError:
        return
    assert isinstance(msg, Decodable)
