"""PlanningProblem validation and the JSON problem file: bad input names its field."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from planner.errors import ProblemError
from planner.problem import PlanningProblem, RobotStart, TaskRequest
from planner.problem_file import load_problem
from schemas.config import AcoConfig
from tests.planner.test_legs import GridRoadmap

REPO_ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = REPO_ROOT / "deploy" / "examples" / "problem.json"


def _problem(**kw: Any) -> PlanningProblem:
    rm = GridRoadmap(4, 4)
    robots = kw.pop("robots", (RobotStart("r1", 0.0, 0.0, 0.0),))
    tasks = kw.pop("tasks", (TaskRequest("t1", "o1", "c3_3", 0.0, 30.0),))
    return PlanningProblem(rm, robots, tasks, **kw)


def test_valid_problem_builds() -> None:
    """A well-formed problem keeps its robots and tasks as tuples."""
    p = _problem(robots=[RobotStart("r1", 0, 0, 0), RobotStart("r2", 1, 1, 0, ready_at=3.0)])
    assert isinstance(p.robots, tuple) and len(p.robots) == 2
    assert p.start_time == 0.0
    assert p.task("t1").station == "c3_3"


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"robots": ()}, r"robots: at least one robot"),
        ({"robots": (RobotStart("r1", 0, 0, 0), RobotStart("r1", 1, 0, 0))},
         r"robots\[1\]\.robot_id 'r1': repeated"),
        ({"robots": (RobotStart("r1", math.nan, 0, 0),)}, r"robots\[0\]\.x: must be a finite"),
        ({"robots": (RobotStart("r1", 0, 0, math.inf),)}, r"robots\[0\]\.theta"),
        ({"tasks": (TaskRequest("t1", "o", "x9", 0, 1),)},
         r"tasks\[0\]\.station 'x9': not a station of the roadmap"),
        ({"tasks": (TaskRequest("t1", "o", "c1_1", 0, 1), TaskRequest("t1", "o", "c1_2", 0, 1))},
         r"tasks\[1\]\.task_id 't1': repeated"),
        ({"tasks": (TaskRequest("t1", "o", "c1_1", 5, 1),)}, r"tasks\[0\]: earliest 5 > latest 1"),
        ({"tasks": (TaskRequest("t1", "o", "c1_1", 0, math.nan),)}, r"tasks\[0\]\.latest"),
        ({"tasks": (TaskRequest("t1", "o", "c1_1", 0, 1, -2.0),)},
         r"tasks\[0\]\.service_time: must be >= 0"),
        ({"turn_threshold": 4.0}, r"turn_threshold: must lie in \[0, pi\]"),
    ],
)
def test_bad_problem_names_field(kw: dict[str, Any], match: str) -> None:
    """Each malformed problem raises ProblemError naming the offending field."""
    with pytest.raises(ProblemError, match=match):
        _problem(**kw)


def test_example_problem_file_loads() -> None:
    """deploy/examples/problem.json builds the paper map problem and its ACO params."""
    problem, aco = load_problem(EXAMPLE)
    assert isinstance(aco, AcoConfig)
    assert [r.robot_id for r in problem.robots] == ["r1", "r2", "r3"]
    assert len(problem.tasks) == 8
    dock1 = problem.roadmap.positions[problem.roadmap.stations["dock1"]]
    assert (problem.robots[0].x, problem.robots[0].y) == pytest.approx(tuple(dock1))
    assert problem.robots[2].x == pytest.approx(12.3)
    assert problem.turn_threshold == pytest.approx(0.3927)


def _write(tmp_path: Path, doc: Any) -> Path:
    p = tmp_path / "problem.json"
    p.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return p


def _doc(**changes: Any) -> dict[str, Any]:
    doc = json.loads(EXAMPLE.read_text())
    doc.update(changes)
    return doc


@pytest.mark.parametrize(
    ("doc", "match"),
    [
        ("{not json", r"invalid JSON at line 1 column 2"),
        (_doc(robots=[]), r"robots: List should have at least 1 item"),
        (_doc(extra=1), r"extra: Extra inputs are not permitted"),
        (_doc(tasks=[{"task_id": "t1", "station": "s01",
                      "window": {"earliest": 9, "latest": 3}}]), r"tasks\.0\.window"),
        (_doc(tasks=[{"task_id": "t1", "station": "nowhere",
                      "window": {"earliest": 0, "latest": 3}}]),
         r"tasks\[0\]\.station 'nowhere': not a station of the roadmap"),
        (_doc(robots=[{"robot_id": "r1", "start": "dock9"}]),
         r"robots\[0\]\.start 'dock9': not a station"),
        (_doc(robots=[{"robot_id": "r1", "start": "dock1"}, {"robot_id": "r1", "start": "dock2"}]),
         r"robots: ids repeated: \['r1'\]"),
        (_doc(weights={"w1": 0.5, "w2": 0.5, "w3": 0.5, "w4": 0.0}),
         r"weights: w1\+w2\+w3\+w4 must equal 1"),
        (_doc(aco={"n_ants": 0}), r"aco\.n_ants: Input should be greater than or equal to 1"),
        (_doc(turn_threshold_rad=7), r"turn_threshold_rad: Input should be less than or equal"),
        (_doc(map={"kind": "moon"}), r"map: Input tag 'moon' found using 'kind' does not match"),
    ],
)
def test_bad_problem_file_is_clear(tmp_path: Path, doc: Any, match: str) -> None:
    """A bad problem file raises one ProblemError naming the file and the field."""
    path = _write(tmp_path, doc)
    with pytest.raises(ProblemError, match=match) as err:
        load_problem(path)
    assert str(path) in str(err.value)


def test_missing_problem_file(tmp_path: Path) -> None:
    """A missing file is a one-line error, not a traceback."""
    with pytest.raises(ProblemError, match="no such file"):
        load_problem(tmp_path / "absent.json")
