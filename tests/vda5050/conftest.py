"""The official VDA 5050 2.1.0 JSON schemas, from `../shared/vda5050/2.1.0/` beside the repo.

They are MIT reference data kept outside the repository; without them the schema
checks skip and the rest of the tests still run.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from vda5050.messages import Decodable

ROOT = Path(__file__).resolve().parents[2]
SCHEMA_DIR = ROOT / ".." / "shared" / "vda5050" / "2.1.0"
TOPICS = ("order", "instantActions", "state", "connection", "factsheet")
# What we send: the spec's YYYY-MM-DDTHH:mm:ss.ffZ, with milliseconds.
OUR_TIMESTAMP = re.compile(r"^\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2}\.\d{3}Z$")

Check = Callable[[str, "Decodable | dict[str, Any]"], None]


@pytest.fixture(scope="session")
def validators() -> dict[str, Any]:
    jsonschema = pytest.importorskip("jsonschema")
    if not SCHEMA_DIR.is_dir():
        pytest.skip(f"no VDA 5050 schemas at {SCHEMA_DIR} (../shared/vda5050 is absent)")
    out = {}
    for name in TOPICS:
        schema = json.loads((SCHEMA_DIR / f"{name}.schema").read_text())
        cls = jsonschema.validators.validator_for(schema)
        out[name] = cls(schema, format_checker=cls.FORMAT_CHECKER)
    return out


@pytest.fixture(scope="session")
def schema_valid(validators: dict[str, Any]) -> Check:
    """Assert that a message (a model, or its JSON as a dict) is valid for topic `name`."""

    def check(name: str, msg: Decodable | dict[str, Any]) -> None:
        doc = json.loads(msg.to_bytes()) if isinstance(msg, Decodable) else msg
        errors = sorted(validators[name].iter_errors(doc), key=lambda e: list(e.path))
        assert not errors, "\n".join(
            f"{name}: {'/'.join(map(str, e.path)) or '<document>'}: {e.message}" for e in errors)
        if isinstance(msg, Decodable) and "timestamp" in doc:
            # jsonschema checks `date-time` only with rfc3339-validator installed.
            assert OUR_TIMESTAMP.match(doc["timestamp"]), doc["timestamp"]

    return check
