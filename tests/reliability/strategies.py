"""Hypothesis strategies for hostile payloads: raw bytes, JSON of any shape, mutated orders."""

from __future__ import annotations

import json
from typing import Any

from hypothesis import strategies as st

IDS = st.from_regex(r"[A-Za-z0-9_.-]{1,12}", fullmatch=True)
WEIRD_STRINGS = st.sampled_from(
    ["", " ", "a/b", "*", "**", "$", "#", "?", "x" * 300, "\u00e9\u00e8", "\x00", "null"])
WEIRD_NUMBERS: st.SearchStrategy[Any] = st.sampled_from(
    [-1, -1e300, 1e300, 0, 1e9 + 1, 2**63, -0.0, 3.5, "5", None, True, [], {}])

JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=20),
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=8), inner,
                                                                max_size=5),
    max_leaves=20,
)


def base_order(order_id: str, station: str) -> dict[str, Any]:
    return {"order_id": order_id, "tasks": [
        {"task_id": "t1", "station": station, "window": {"earliest": 0, "latest": 500},
         "service_time": 1}]}


@st.composite
def mutated_orders(draw: st.DrawFn, station: str) -> bytes:
    """A valid order with one field broken (or an extra field added)."""
    doc = base_order(draw(IDS), station)
    task = doc["tasks"][0]
    target = draw(st.sampled_from(
        ["order_id", "tasks", "task_id", "station", "earliest", "latest", "service_time",
         "window", "extra", "schema_version", "priority", "absolute_time"]))
    value = draw(WEIRD_STRINGS | WEIRD_NUMBERS | JSON_VALUES)
    if target in ("order_id", "tasks", "schema_version", "priority", "absolute_time"):
        doc[target] = value
    elif target in ("task_id", "station", "service_time", "window"):
        task[target] = value
    elif target in ("earliest", "latest"):
        task["window"][target] = value
    else:
        doc[draw(st.text(min_size=1, max_size=8))] = value
    return json.dumps(doc, allow_nan=True).encode()


def raw_payloads(station: str) -> st.SearchStrategy[bytes]:
    """Any of: random bytes, random JSON, mutated orders, NaN/Infinity literals, huge payloads."""
    nan_doc = json.dumps(base_order("nan1", station)).replace('"earliest": 0',
                                                              '"earliest": NaN').encode()
    return st.one_of(
        st.binary(max_size=200),
        JSON_VALUES.map(lambda v: json.dumps(v).encode()),
        mutated_orders(station),
        st.just(nan_doc),
        st.just(json.dumps(base_order("inf1", station)).replace("500", "Infinity").encode()),
        st.just(b"{" * 10000),
        st.just(b"[" + b"1," * 200000 + b"1]"),
        st.integers(300_000, 600_000).map(lambda n: b'{"order_id":"' + b"x" * n + b'"}'),
    )
