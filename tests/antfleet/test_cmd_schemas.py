"""`antfleet schemas` and `antfleet validate` through main()."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from antfleet.cli import main


def test_schemas_export(tmp_path: Path) -> None:
    """Every model's JSON Schema is written and parses."""
    assert main(["schemas", "--out", str(tmp_path)]) == 0
    files = sorted(p.name for p in tmp_path.glob("*.schema.json"))
    assert "Order.schema.json" in files and "RobotState.schema.json" in files
    for p in tmp_path.glob("*.schema.json"):
        assert "properties" in json.loads(p.read_text()) or "$defs" in json.loads(p.read_text())


def test_validate_ok_and_problems(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """OK for a valid order; one line per problem and exit 1 for a bad one."""
    good = tmp_path / "good.json"
    good.write_text(json.dumps({"order_id": "o1", "tasks": [
        {"task_id": "t1", "station": "s01", "window": {"earliest": 1, "latest": 2}}]}))
    assert main(["validate", "order", str(good)]) == 0
    assert capsys.readouterr().out.strip() == "OK"
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"order_id": "o/1", "tasks": []}))
    assert main(["validate", "order", str(bad)]) == 1
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 2 and lines[0].startswith("order_id:") and lines[1].startswith("tasks:")


def test_validate_shipped_fleet_config() -> None:
    """deploy/fleet.toml is a valid config."""
    repo = Path(__file__).resolve().parents[2]
    assert main(["validate", "config", str(repo / "deploy" / "fleet.toml")]) == 0
