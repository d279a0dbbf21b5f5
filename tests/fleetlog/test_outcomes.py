"""Task outcomes read back from real MCAP runs: consistent counts."""

from __future__ import annotations

from pathlib import Path

import pytest

from fleetlog.analyze import Kpis, analyze, format_analysis, load_run
from fleetlog.record import RunWriter
from schemas.common import Message
from schemas.orders import OrderState, OrderStatus, TaskState, TaskStatus, TimeWindow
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
         arrived: float | None = None, done: float | None = None) -> TaskStatus:
    return TaskStatus(task_id=tid, station="s1", window=TimeWindow(earliest=0.0, latest=latest),
                      state=state, robot_id=robot, arrived_at=arrived, done_at=done)


def status(oid: str, state: OrderState, t: float,
           tasks: list[TaskStatus]) -> tuple[str, OrderStatus]:
    return KEYS.order_status(oid), OrderStatus(stamp=t, order_id=oid, state=state, tasks=tasks)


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
