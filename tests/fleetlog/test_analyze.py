"""Analysis of a synthetic run whose answers are known by construction."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from antfleet.cli import main
from fleetlog.analyze import analyze, load_run
from fleetlog.plots import write_plots
from fleetlog.record import RunWriter
from planner.metrics import path_metrics
from schemas.config import FleetConfig, RobotConfig
from schemas.orders import OrderState, OrderStatus, TaskState, TaskStatus, TimeWindow
from schemas.robot import (
    EventKind,
    Plan,
    Pose2D,
    RobotEvent,
    RobotMode,
    RobotState,
    Waypoint,
)
from tests.fleetlog.samples import FLEET, KEYS, small_map

T0 = 1_700_000_000_000_000_000


def l_path() -> list[tuple[float, float, float, float, float]]:
    """r1 at 10 Hz: (0,0)->(4,0) at 1 m/s, turn in place to +90 deg, (4,0)->(4,3)."""
    rows = [(i * 0.1, i * 0.1, 0.0, 0.0, 1.0) for i in range(41)]  # t 0..4.0
    rows += [(4.0 + k * 0.1, 4.0, 0.0, math.pi / 2 * k / 10, 0.0) for k in range(1, 11)]
    rows += [(5.0 + j * 0.1, 4.0, j * 0.1, math.pi / 2, 1.0) for j in range(1, 31)]  # to 8.0
    return rows


def status(oid: str, state: OrderState, t: float, tasks: list[TaskStatus]) -> OrderStatus:
    return OrderStatus(stamp=t, order_id=oid, state=state, tasks=tasks)


def task(tid: str, state: TaskState, lo: float, hi: float, robot: str | None = None,
         arrived: float | None = None, done: float | None = None) -> TaskStatus:
    return TaskStatus(task_id=tid, station="s1", window=TimeWindow(earliest=lo, latest=hi),
                      state=state, robot_id=robot, arrived_at=arrived, done_at=done)


def build_run(path: Path) -> None:
    cfg = FleetConfig(fleet=FLEET, robots=[RobotConfig(robot_id="r1", start=Pose2D(x=0, y=0)),
                                           RobotConfig(robot_id="r2", start=Pose2D(x=6, y=1.5))])
    msgs: list[tuple[str, object, float]] = [(KEYS.map(), small_map(), 0.0)]
    for t, x, y, th, v in l_path():
        msgs.append((KEYS.robot_state("r1"), RobotState(
            stamp=t, robot_id="r1", pose=Pose2D(x=x, y=y, theta=th), speed=v,
            mode=RobotMode.MOVING), t))
        msgs.append((KEYS.robot_state("r2"), RobotState(
            stamp=t, robot_id="r2", pose=Pose2D(x=6.0, y=1.5, theta=0.0), speed=0.0,
            mode=RobotMode.IDLE), t))
    pending = [task("t1", TaskState.PENDING, 0, 10), task("t2", TaskState.PENDING, 0, 6)]
    msgs += [
        (KEYS.order_status("o1"), status("o1", OrderState.ACCEPTED, 0.0, pending), 0.0),
        (KEYS.order_status("o2"), status("o2", OrderState.ACCEPTED, 0.2,
                                         [task("t3", TaskState.PENDING, 0, 20)]), 0.2),
        (KEYS.order_status("o3"), status("o3", OrderState.REJECTED, 0.3, []), 0.3),
        (KEYS.order_status("o1"), status("o1", OrderState.PLANNED, 0.5, pending), 0.5),
        (KEYS.order_status("o2"), status("o2", OrderState.PLANNED, 1.2,
                                         [task("t3", TaskState.ASSIGNED, 0, 20, "r2")]), 1.2),
        (KEYS.order_status("o1"), status("o1", OrderState.LATE, 9.0, [
            task("t1", TaskState.DONE, 0, 10, "r1", arrived=4.0, done=5.0),
            task("t2", TaskState.LATE, 0, 6, "r1", arrived=8.0, done=8.5)]), 9.0),
    ]
    wp = [Waypoint(x=0, y=0, theta=0, t=0.5), Waypoint(x=4, y=0, theta=0, t=4.5)]
    msgs += [
        (KEYS.robot_plan("r1"), Plan(stamp=0.5, robot_id="r1", plan_id="p1", revision=0,
                                     waypoints=wp), 0.5),
        (KEYS.robot_plan("r1"), Plan(stamp=3.0, robot_id="r1", plan_id="p1", revision=1,
                                     waypoints=wp), 3.0),
        (KEYS.robot_plan("r1"), Plan(stamp=3.0, robot_id="r1", plan_id="p1", revision=1,
                                     waypoints=wp), 3.0),  # re-sent: not a replan
        (KEYS.robot_plan("r2"), Plan(stamp=1.2, robot_id="r2", plan_id="p2", revision=0,
                                     waypoints=wp), 1.2),
        (KEYS.robot_events("r1"), RobotEvent(stamp=3.0, robot_id="r1",
                                             kind=EventKind.CONFLICT_DETECTED), 3.0),
        (KEYS.robot_events("r1"), RobotEvent(stamp=3.0, robot_id="r1",
                                             kind=EventKind.REPLAN_REQUESTED), 3.0),
    ]
    msgs.sort(key=lambda m: m[2])
    with open(path, "wb") as fh:
        w = RunWriter(fh, fleet=FLEET, config=cfg)
        for i, (key, msg, t) in enumerate(msgs):
            w.write_sample(key, msg.to_bytes(), T0 + int(t * 1e9) + i)  # type: ignore[attr-defined]
        w.close()


@pytest.fixture(scope="module")
def run_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("an") / "synthetic.mcap"
    build_run(path)
    return path


def test_l_path_geometry_is_known(run_file: Path) -> None:
    """Length 7 m, one 90-degree turn: planner.metrics on the L's three corner points."""
    a = analyze(load_run(run_file))
    r1, r2 = a.robots["r1"], a.robots["r2"]
    assert r1.distance_m == pytest.approx(7.0, abs=1e-9)
    assert r1.turns == 1
    assert r1.turning_rad == pytest.approx(math.pi / 2, abs=1e-9)
    expected = path_metrics(np.array([(0.0, 0.0), (4.0, 0.0), (4.0, 3.0)]), a.turn_threshold_rad)
    assert r1.curvature_std == pytest.approx(expected.curvature_std, abs=1e-9)
    assert r1.f4_rad == pytest.approx(expected.f4, abs=1e-9)
    assert r1.mean_turn_rad == pytest.approx(math.pi / 2, abs=1e-9)
    assert (r2.distance_m, r2.turns) == (0.0, 0)
    assert a.fleet.distance_m == pytest.approx(7.0, abs=1e-9)
    assert r1.max_speed == 1.0 and r1.states == 81


def test_tasks_orders_and_latency_are_known(run_file: Path) -> None:
    """3 tasks: one on time, one late, one unserved; rejected order not counted."""
    a = analyze(load_run(run_file))
    f = a.fleet
    assert (f.tasks, f.completed, f.on_time, f.late, f.unserved) == (3, 2, 1, 1, 1)
    assert f.completion_pct == pytest.approx(100 / 3)
    assert f.makespan_s == pytest.approx(8.5)  # last done (8.5) - first acceptance (0.0)
    assert a.robots["r1"].makespan_s == pytest.approx(8.5)
    assert (a.robots["r2"].tasks, a.robots["r2"].unserved) == (1, 1)
    orders = {o.order_id: o for o in a.orders}
    assert orders["o1"].to_planned == pytest.approx(0.5)
    assert orders["o1"].to_done == pytest.approx(9.0)
    assert orders["o2"].to_planned == pytest.approx(1.0) and orders["o2"].to_done is None
    assert orders["o3"].final_state == "rejected"
    assert a.latency_to_planned.mean == pytest.approx(0.75)
    assert (f.plans, f.replans, f.conflicts, f.replan_requests) == (3, 1, 1, 1)
    assert a.robots["r1"].replans == 1 and a.robots["r2"].replans == 0


def test_min_clearance_is_known(run_file: Path) -> None:
    """r1 passes r2 at 1.5 m gap: 6 - 0.3 (r2 half length) - (4 + 0.2) (r1 half width)."""
    a = analyze(load_run(run_file))
    assert a.clearance is not None
    assert a.clearance.robots == ("r1", "r2")
    assert a.clearance.distance == pytest.approx(1.5, abs=1e-6)
    assert 6.0 <= a.clearance.t <= 7.0


def test_cli_json_csv_and_plots(run_file: Path, tmp_path: Path,
                                capsys: pytest.CaptureFixture[str]) -> None:
    """`antfleet analyze --json --csv --plot` prints JSON and writes the tables and figures."""
    rc = main(["analyze", str(run_file), "--json", "--csv", str(tmp_path / "csv"),
               "--plot", str(tmp_path / "plots")])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["fleet"]["on_time"] == 1 and out["robots"]["r1"]["turns"] == 1
    assert any(t["topic"].endswith("robots/r1/state") and t["count"] == 81
               for t in out["info"]["topics"])
    with open(tmp_path / "csv" / "tasks.csv") as fh:
        assert len(list(csv.DictReader(fh))) == 3
    for name in ("trajectories.png", "gantt.png", "speed.png"):
        assert (tmp_path / "plots" / name).stat().st_size > 5000
    assert main(["analyze", str(run_file)]) == 0
    text = capsys.readouterr().out
    assert "completion 33.3 %" in text and "min clearance 1.500 m" in text
    # The topic table is `log info`'s alone; analyze keeps the file summary and topic count.
    assert "topics:    14" in text and "robots/r1/state" not in text and " msgs " not in text
    assert main(["log", "info", str(run_file)]) == 0
    info = capsys.readouterr().out
    assert "topics:    14" in info and "robots/r1/state" in info and " msgs " in info


def test_plots_direct(run_file: Path, tmp_path: Path) -> None:
    """write_plots works on a decoded run and returns three PNG paths."""
    run = load_run(run_file)
    paths = write_plots(run, analyze(run), tmp_path)
    assert [Path(p).name for p in paths] == ["trajectories.png", "gantt.png", "speed.png"]


def test_overlapping_footprints_report_zero_clearance() -> None:
    """Two robots crossing the same spot at the same time: clearance 0, flagged as overlap."""
    from fleetlog.analyze import Trajectory, min_clearance

    t = np.arange(0, 2.01, 0.1)
    a = Trajectory("a", t, t, np.zeros_like(t), np.zeros_like(t), np.ones_like(t))
    b = Trajectory("b", t, 2 - t, np.zeros_like(t), np.zeros_like(t), np.ones_like(t))
    c = min_clearance({"a": a, "b": b}, {})
    assert c is not None and c.overlap and c.distance == 0.0 and c.robots == ("a", "b")


def test_simplify_keeps_corners_and_reversals() -> None:
    """Collinear samples and sub-tolerance jitter go; corners and a reversal stay."""
    from fleetlog.analyze import simplify

    line = [(x / 10, 0.0) for x in range(51)] + [(5.0, y / 10) for y in range(1, 31)]
    assert simplify(np.array(line)).tolist() == [[0.0, 0.0], [5.0, 0.0], [5.0, 3.0]]
    back = np.array([(0.0, 0.0), (5.0, 0.0), (2.0, 0.0)])
    assert simplify(back).tolist() == back.tolist()  # 0 -> 5 -> 2 is 8 m, not 2
    # Reversals inside the chord's extent (as a replanned robot drives them), densely sampled.
    xs = np.concatenate([np.linspace(13, 11.98, 30), np.linspace(11.98, 12.75, 20),
                         np.linspace(12.75, 10.29, 50)])
    rev = simplify(np.stack([xs, np.full_like(xs, 12.75)], axis=1))
    assert rev[:, 0].tolist() == [13.0, 11.98, 12.75, 10.29]
    jitter = np.array([(0.0, 0.0), (1.0, 0.004), (2.0, -0.003), (3.0, 0.0)])
    assert simplify(jitter).tolist() == [[0.0, 0.0], [3.0, 0.0]]
