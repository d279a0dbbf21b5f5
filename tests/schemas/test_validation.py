"""Bad orders, configs and map files are rejected with a message naming the field."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any

import pytest

from schemas import DecodeError, Order, PayloadTooLarge
from schemas.common import MAX_PAYLOAD_BYTES
from schemas.validate import validate_data, validate_file


def good_order() -> dict[str, Any]:
    return {
        "order_id": "o-1",
        "tasks": [
            {"task_id": "t1", "station": "s01", "window": {"earliest": 5, "latest": 30},
             "service_time": 2},
        ],
    }


def good_config() -> dict[str, Any]:
    return {"fleet": "default", "robots": [{"robot_id": "r1", "start": "dock1"}]}


def _set(doc: dict[str, Any], path: str, value: Any) -> dict[str, Any]:
    out = copy.deepcopy(doc)
    parts = path.split(".")
    cur: Any = out
    for p in parts[:-1]:
        cur = cur[int(p)] if isinstance(cur, list) else cur[p]
    last = parts[-1]
    if isinstance(cur, list):
        cur[int(last)] = value
    elif value is _DELETE:
        del cur[last]
    else:
        cur[last] = value
    return out


_DELETE = object()

BAD_ORDERS: list[tuple[str, dict[str, Any], str]] = [
    ("wrong type for window", _set(good_order(), "tasks.0.window", "soon"), "tasks.0.window"),
    ("NaN earliest", _set(good_order(), "tasks.0.window.earliest", math.nan),
     "tasks.0.window.earliest"),
    ("infinite latest", _set(good_order(), "tasks.0.window.latest", math.inf),
     "tasks.0.window.latest"),
    ("negative earliest", _set(good_order(), "tasks.0.window.earliest", -1),
     "tasks.0.window.earliest"),
    ("inverted window", _set(good_order(), "tasks.0.window", {"earliest": 30, "latest": 5}),
     "tasks.0.window"),
    ("unknown field", _set(good_order(), "colour", "red"), "colour"),
    ("unknown task field", _set(good_order(), "tasks.0.weight", 3), "tasks.0.weight"),
    ("empty tasks", _set(good_order(), "tasks", []), "tasks"),
    ("oversized task list",
     _set(good_order(), "tasks", [
         {"task_id": f"t{i}", "station": "s01", "window": {"earliest": 0, "latest": 9}}
         for i in range(51)]), "tasks"),
    ("bad order id (slash)", _set(good_order(), "order_id", "a/b"), "order_id"),
    ("bad order id (wildcard)", _set(good_order(), "order_id", "a*"), "order_id"),
    ("empty order id", _set(good_order(), "order_id", ""), "order_id"),
    ("over-long id", _set(good_order(), "order_id", "x" * 65), "order_id"),
    ("bad station id", _set(good_order(), "tasks.0.station", "s 01"), "tasks.0.station"),
    ("missing station", _set(good_order(), "tasks.0.station", _DELETE), "tasks.0.station"),
    ("negative service", _set(good_order(), "tasks.0.service_time", -2), "tasks.0.service_time"),
    ("huge service", _set(good_order(), "tasks.0.service_time", 1e9), "tasks.0.service_time"),
    ("string priority", _set(good_order(), "priority", "high"), "priority"),
    ("wrong schema version", _set(good_order(), "schema_version", 2), "schema_version"),
    ("duplicate task ids",
     _set(good_order(), "tasks", [good_order()["tasks"][0], good_order()["tasks"][0]]), "t1"),
]

BAD_CONFIGS: list[tuple[str, dict[str, Any], str]] = [
    ("no robots", _set(good_config(), "robots", []), "robots"),
    ("repeated robot id",
     _set(good_config(), "robots", [{"robot_id": "r1", "start": "dock1"}] * 2), "r1"),
    ("negative speed", _set(good_config(), "speed", -1), "speed"),
    ("weights not summing to 1",
     _set(good_config(), "planner", {"weights": {"w1": 0.5, "w2": 0.5, "w3": 0.5, "w4": 0}}),
     "planner.weights"),
    ("bad map kind", _set(good_config(), "map", {"kind": "lunar"}), "map"),
    ("zero max speed",
     _set(good_config(), "robots", [{"robot_id": "r1", "start": "dock1",
                                     "kinematics": {"max_speed": 0}}]),
     "robots.0.kinematics.max_speed"),
    ("unknown section", _set(good_config(), "dispatch", {}), "dispatch"),
]


@pytest.mark.parametrize(("case", "doc", "field"), BAD_ORDERS, ids=[c[0] for c in BAD_ORDERS])
def test_bad_order_rejected_naming_field(case: str, doc: dict[str, Any], field: str) -> None:
    """Each bad order gives at least one problem line that names the offending field."""
    problems = validate_data("order", doc)
    assert problems, f"{case}: accepted"
    assert any(field in line for line in problems), problems


@pytest.mark.parametrize(("case", "doc", "field"), BAD_CONFIGS, ids=[c[0] for c in BAD_CONFIGS])
def test_bad_config_rejected_naming_field(case: str, doc: dict[str, Any], field: str) -> None:
    """Each bad fleet config gives a problem line that names the offending field."""
    problems = validate_data("config", doc)
    assert problems, f"{case}: accepted"
    assert any(field in line for line in problems), problems


def test_good_documents_validate() -> None:
    """The reference order and config are valid."""
    assert validate_data("order", good_order()) == []
    assert validate_data("config", good_config()) == []
    assert validate_data("order", {"orders": [good_order()]}) == []


def test_payload_size_limit_enforced_before_parsing() -> None:
    """A payload over the limit is refused without being parsed."""
    blob = b"{" + b" " * MAX_PAYLOAD_BYTES + b"}"
    with pytest.raises(PayloadTooLarge, match="exceeds the limit"):
        Order.from_bytes(blob)


def test_garbage_bytes_are_a_decode_error() -> None:
    """Non-JSON bytes raise DecodeError, never a crash of another kind."""
    with pytest.raises(DecodeError):
        Order.from_bytes(b"\xff\x00garbage")


def test_wire_round_trip() -> None:
    """An order survives to_bytes/from_bytes unchanged."""
    order = Order.model_validate(good_order())
    assert Order.from_bytes(order.to_bytes()) == order


def test_validate_file_reports_invalid_json(tmp_path: Path) -> None:
    """A file that is not JSON is one clear problem, not a traceback."""
    p = tmp_path / "o.json"
    p.write_text("{not json")
    [problem] = validate_file("order", p)
    assert "not valid JSON" in problem


def test_validate_toml_config(tmp_path: Path) -> None:
    """The fleet config validates from TOML."""
    p = tmp_path / "fleet.toml"
    p.write_text('fleet = "f1"\n[[robots]]\nrobot_id = "r1"\nstart = {x = 1.0, y = 1.0}\n')
    assert validate_file("config", p) == []
    json.dumps(validate_file("config", p))
