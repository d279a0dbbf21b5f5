"""Task and order outcomes read back from real MCAP runs: consistent counts, reason codes."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from antfleet.cli import main
from fleetlog.analyze import Analysis, Kpis, analyze, format_analysis, load_run
from fleetlog.record import RunWriter
from schemas.common import Message
from schemas.orders import (
    OrderState,
    OrderStatus,
    OutcomeCode,
    RejectCode,
    TaskState,
    TaskStatus,
    TimeWindow,
)
from schemas.robot import EventKind, RobotEvent
from tests.fleetlog.samples import FLEET, KEYS

T0 = 1_700_000_000_000_000_000


def write(path: Path, msgs: list[tuple[str, Message]]) -> Path:
    """Write `msgs` in order, as the recorder would have received them."""
    with open(path, "wb") as fh:
        w = RunWriter(fh, fleet=FLEET)
        for i, (key, m) in enumerate(msgs):
            w.write_sample(key, m.to_bytes(), T0 + int(m.stamp * 1e9) + i)
        w.close()
    return path


def task(tid: str, state: TaskState, latest: float = 10.0, robot: str | None = None,
         arrived: float | None = None, done: float | None = None,
         code: OutcomeCode | None = None, reason: str | None = None) -> TaskStatus:
    return TaskStatus(task_id=tid, station="s1", window=TimeWindow(earliest=0.0, latest=latest),
                      state=state, robot_id=robot, arrived_at=arrived, done_at=done, code=code,
                      reason=reason)


def status(oid: str, state: OrderState, t: float, tasks: list[TaskStatus],
           code: OutcomeCode | RejectCode | None = None, reason: str | None = None,
           accepted_at: float | None = None) -> tuple[str, OrderStatus]:
    return KEYS.order_status(oid), OrderStatus(stamp=t, order_id=oid, state=state, tasks=tasks,
                                               code=code, reason=reason,
                                               accepted_at=accepted_at)


def event(robot: str, kind: EventKind, oid: str, tid: str, t: float) -> tuple[str, RobotEvent]:
    return KEYS.robot_events(robot), RobotEvent(stamp=t, robot_id=robot, kind=kind,
                                                order_id=oid, task_id=tid)


ARRIVED, DONE = EventKind.TASK_ARRIVED, EventKind.TASK_DONE


def assert_consistent(k: Kpis) -> None:
    assert k.on_time + k.late == k.completed
    assert k.completed + k.unserved == k.tasks
    assert k.completion_pct == pytest.approx(100.0 * k.on_time / k.tasks if k.tasks else 100.0)


def test_on_time_never_exceeds_completed(tmp_path: Path) -> None:
    """The reported `completed 7, on time 8`: arrivals alone used to count as on time.

    t1 is in service when the log ends; t2's robot arrived, was lost and the task expired;
    t5's first robot arrived on time and was lost, a second served it late. Before, all
    three counted on time and t1, t2 neither completed nor unserved."""
    msgs = [
        status("o1", OrderState.ACCEPTED, 0.0, [task("t1", TaskState.PENDING)]),
        status("o2", OrderState.ACCEPTED, 0.0, [task("t2", TaskState.PENDING)]),
        status("o3", OrderState.ACCEPTED, 0.0, [task("t3", TaskState.PENDING)]),
        status("o4", OrderState.ACCEPTED, 0.0, [task("t4", TaskState.PENDING, latest=5.0)]),
        status("o5", OrderState.ACCEPTED, 0.0, [task("t5", TaskState.PENDING)]),
        event("r2", ARRIVED, "o3", "t3", 2.0),
        event("r1", ARRIVED, "o5", "t5", 2.0),
        event("r1", ARRIVED, "o2", "t2", 3.0),
        event("r2", DONE, "o3", "t3", 3.0),
        event("r2", DONE, "o3", "t3", 3.5),  # reported twice
        status("o3", OrderState.COMPLETED, 3.0,
               [task("t3", TaskState.DONE, robot="r2", arrived=2.0, done=3.0)]),
        status("o3", OrderState.COMPLETED, 3.5,  # republished
               [task("t3", TaskState.DONE, robot="r2", arrived=2.0, done=3.0)]),
        event("r1", ARRIVED, "o1", "t1", 4.0),
        status("o1", OrderState.IN_PROGRESS, 4.0,
               [task("t1", TaskState.IN_SERVICE, robot="r1", arrived=4.0)]),
        status("o4", OrderState.LATE, 7.0,
               [task("t4", TaskState.LATE, latest=5.0, robot="r2", arrived=6.0, done=7.0)]),
        # r1 lost: t2 back to pending (arrival cleared), then its window closed.
        status("o2", OrderState.FAILED, 11.0, [task("t2", TaskState.UNSERVED)]),
        event("r2", ARRIVED, "o5", "t5", 12.0),
        event("r2", DONE, "o5", "t5", 13.0),
        status("o5", OrderState.LATE, 13.0, [task("t5", TaskState.LATE, robot="r2")]),
    ]
    a = analyze(load_run(write(tmp_path / "run.mcap", msgs)))
    f = a.fleet
    assert (f.tasks, f.completed, f.on_time, f.late, f.unserved) == (5, 3, 1, 2, 2)
    for k in [f, *a.robots.values()]:
        assert_consistent(k)
    rows = {t.task_id: t for t in a.tasks}
    assert (rows["t1"].arrival, rows["t1"].served, rows["t1"].on_time) == (4.0, False, False)
    assert (rows["t5"].robot_id, rows["t5"].arrival, rows["t5"].late) == ("r2", 12.0, True)
    assert [t.task_id for t in a.tasks if t.on_time] == ["t3"]
    assert sum(t.served for t in a.tasks) == f.completed
    assert "completed 3, on time 1, late 2, unserved 2" in format_analysis(a)


def outcome_run(path: Path) -> Path:
    """Orders ending every way the dispatcher reports, with codes and reasons."""
    expired = "window closed at 10.0 s before any robot got there"
    msgs = [
        status("o1", OrderState.ACCEPTED, 0.0, [task("t1", TaskState.PENDING)]),
        status("o2", OrderState.ACCEPTED, 0.0, [task("t2", TaskState.PENDING)]),
        status("o3", OrderState.ACCEPTED, 0.0, [task("t3", TaskState.PENDING)]),
        # Recorded from planned on: the acceptance time comes from `accepted_at`.
        status("o4", OrderState.PLANNED, 1.5, [task("t4", TaskState.ASSIGNED, robot="r1")],
               accepted_at=1.0),
        status("o5", OrderState.ACCEPTED, 0.0, [task("t5", TaskState.PENDING)]),
        status("o6", OrderState.ACCEPTED, 0.0, [task("t6", TaskState.PENDING)]),
        status("o7", OrderState.REJECTED, 0.5, [], code=RejectCode.UNKNOWN_STATION,
               reason="station 'zz' is not on the map"),
        status("o3", OrderState.CANCELLED, 2.0, [task("t3", TaskState.CANCELLED)],
               code=OutcomeCode.CANCELLED_BY_CLIENT, reason="cancelled by client"),
        status("o4", OrderState.COMPLETED, 4.0,
               [task("t4", TaskState.DONE, robot="r1", arrived=3.0, done=4.0)]),
        status("o5", OrderState.IN_PROGRESS, 5.0,
               [task("t5", TaskState.ARRIVED, robot="r1", arrived=5.0)]),
        status("o6", OrderState.FAILED, 8.0, [task(
            "t6", TaskState.UNSERVED, code=OutcomeCode.ROBOT_LOST, reason="r2 dropped out")],
            code=OutcomeCode.ROBOT_LOST, reason="r2 dropped out"),
        # A refused resubmission of o6: its status again, with the refusal's code.
        status("o6", OrderState.FAILED, 9.0, [task(
            "t6", TaskState.UNSERVED, code=OutcomeCode.ROBOT_LOST, reason="r2 dropped out")],
            code=RejectCode.DUPLICATE_ID, reason="order_id 'o6' is already known"),
        status("o1", OrderState.FAILED, 10.5, [task(
            "t1", TaskState.UNSERVED, code=OutcomeCode.WINDOW_EXPIRED, reason=expired)],
            code=OutcomeCode.WINDOW_EXPIRED, reason=expired),
        status("o2", OrderState.LATE, 12.0, [task(
            "t2", TaskState.LATE, robot="r1", arrived=12.0, done=12.5,
            code=OutcomeCode.SERVED_LATE, reason="service started 2.0 s late")],
            code=OutcomeCode.SERVED_LATE, reason="t2 served late"),
    ]
    return write(path, msgs)


def check_outcomes(a: Analysis) -> None:
    orders = {o.order_id: o for o in a.orders}
    assert {o: (r.code, r.reason) for o, r in orders.items()} == {
        "o1": ("window_expired", "window closed at 10.0 s before any robot got there"),
        "o2": ("served_late", "t2 served late"),
        "o3": ("cancelled_by_client", "cancelled by client"),
        "o4": (None, None),
        "o5": (None, None),
        "o6": ("robot_lost", "r2 dropped out"),  # not the refusal's duplicate_id
        "o7": ("unknown_station", "station 'zz' is not on the map"),
    }
    assert orders["o4"].accepted_at == 1.0 and orders["o4"].to_done == pytest.approx(3.0)
    assert a.not_on_time_by_code == {"window_expired": 1, "served_late": 1,
                                     "cancelled_by_client": 1, "robot_lost": 1, "none": 1}
    tasks = {t.task_id: (t.code, t.reason) for t in a.tasks}
    assert tasks == {"t1": ("window_expired",
                            "window closed at 10.0 s before any robot got there"),
                     "t2": ("served_late", "service started 2.0 s late"),
                     "t4": (None, None), "t5": (None, None),
                     "t6": ("robot_lost", "r2 dropped out")}


def test_outcome_codes_and_reasons(tmp_path: Path) -> None:
    """Each order's and task's code and reason; not-on-time orders counted by code."""
    a = analyze(load_run(outcome_run(tmp_path / "run.mcap")))
    check_outcomes(a)
    # Ties in order-id order: o1, o2, o3, o5, o6; the rejected o7 is not counted.
    assert ("  orders 6: on time 1, not on time 5 (window_expired 1, served_late 1, "
            "cancelled_by_client 1, none 1, robot_lost 1); rejected 1"
            in format_analysis(a).splitlines())


def test_outcomes_in_json_and_csv(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`--json` and `--csv` carry code and reason per order and task (empty when absent)."""
    run = outcome_run(tmp_path / "run.mcap")
    assert main(["analyze", str(run), "--json", "--csv", str(tmp_path / "csv")]) == 0
    out = json.loads(capsys.readouterr().out)
    orders = {o["order_id"]: o for o in out["orders"]}
    assert (orders["o6"]["code"], orders["o6"]["on_time"]) == ("robot_lost", False)
    assert orders["o4"]["code"] is None and orders["o4"]["on_time"] is True
    assert {t["task_id"]: t["code"] for t in out["tasks"]}["t1"] == "window_expired"
    assert out["not_on_time_by_code"]["none"] == 1
    with open(tmp_path / "csv" / "orders.csv") as fh:
        rows = {r["order_id"]: r for r in csv.DictReader(fh)}
    assert (rows["o2"]["code"], rows["o2"]["reason"]) == ("served_late", "t2 served late")
    assert (rows["o5"]["code"], rows["o5"]["reason"]) == ("", "")
    with open(tmp_path / "csv" / "tasks.csv") as fh:
        trows = {r["task_id"]: r for r in csv.DictReader(fh)}
    assert trows["t6"]["code"] == "robot_lost" and trows["t6"]["reason"] == "r2 dropped out"
    assert trows["t4"]["code"] == "" and trows["t4"]["reason"] == ""
