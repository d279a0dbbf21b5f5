"""`antfleet plan`: summary and JSON output, benchmark files, one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from antfleet.cli import main

REPO_ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = REPO_ROOT / "deploy" / "examples" / "problem.json"
TSPTW = REPO_ROOT / ".." / "shared" / "benchmarks" / "tsptw" / "instances" / "Dumas"
SOLOMON = REPO_ROOT / ".." / "shared" / "benchmarks" / "vrptw" / "solomon"


def test_plan_summary(capsys: pytest.CaptureFixture[str]) -> None:
    """The summary lists every robot and the on-time total."""
    assert main(["plan", str(EXAMPLE), "--time-limit", "0.5"]) == 0
    out = capsys.readouterr().out
    for rid in ("r1:", "r2:", "r3:"):
        assert rid in out
    assert "on time " in out and "F=" in out


def test_plan_json(capsys: pytest.CaptureFixture[str]) -> None:
    """--json prints routes with timed waypoints, metrics and the unserved reasons."""
    assert main(["plan", str(EXAMPLE), "--json", "--seed", "2", "--time-limit", "0.5"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc["routes"]) == {"r1", "r2", "r3"}
    assert doc["tasks"] == 8
    assert doc["served"] + len(doc["unserved"]) == 8
    for route in doc["routes"].values():
        ts = [w["t"] for w in route["waypoints"]]
        assert ts == sorted(ts)
        for task in route["tasks"]:
            assert route["waypoints"][task["waypoint_index"]]["t"] == pytest.approx(
                task["arrival"])
    assert doc["metrics"]["completion_pct"] == pytest.approx(100.0 * doc["on_time"] / 8)


def test_bad_problem_file_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A bad file: exit 1 with one line naming the file and the field."""
    bad = tmp_path / "bad.json"
    doc = json.loads(EXAMPLE.read_text())
    doc["tasks"][0]["station"] = "nowhere"
    bad.write_text(json.dumps(doc))
    assert main(["plan", str(bad)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert str(bad) in err and "tasks[0].station 'nowhere'" in err


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["plan"], "missing PROBLEM.json"),
        (["plan", str(EXAMPLE), "--time-limit", "0"], "--time-limit: must be > 0"),
        (["plan", str(EXAMPLE), "--customers", "25"], "--customers only applies with --solomon"),
        (["plan", str(EXAMPLE), "--tsptw", "x.txt"], "not both"),
        (["plan", "/nonexistent/problem.json"], "no such file"),
    ],
)
def test_usage_errors(argv: list[str], match: str, capsys: pytest.CaptureFixture[str]) -> None:
    """Misuse exits 1 with a message that says what is wrong."""
    assert main(argv) == 1
    assert match in capsys.readouterr().err


def _first(folder: Path, pattern: str) -> Path:
    files = sorted(folder.glob(pattern)) if folder.is_dir() else []
    if not files:
        pytest.skip(f"benchmark data not present under {folder}")
    return files[0]


def test_tsptw_file(capsys: pytest.CaptureFixture[str]) -> None:
    """--tsptw prints the sequencing core's JSON (cost, tour from 0, feasible, seconds)."""
    pytest.importorskip("planner.tsptw")
    path = _first(TSPTW, "n20*")
    assert main(["plan", "--tsptw", str(path), "--time-limit", "0.5", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert {"cost", "tour", "feasible", "seconds"} <= set(doc)
    assert doc["tour"][0] == 0


def test_solomon_file(capsys: pytest.CaptureFixture[str]) -> None:
    """--solomon prints vehicles, distance, routes, feasible, seconds."""
    pytest.importorskip("planner.solomon")
    path = _first(SOLOMON, "*")
    argv = ["plan", "--solomon", str(path), "--customers", "25", "--time-limit", "0.5", "--json"]
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    assert {"vehicles", "distance", "routes", "feasible", "seconds"} <= set(doc)
