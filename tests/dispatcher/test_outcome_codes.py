"""Every failed, late, unserved or cancelled task and order says why, with a code."""

from __future__ import annotations

from pathlib import Path

from dispatcher.core import CancelRequested, RobotLost
from dispatcher.journal import Journal
from schemas.orders import CancelRequest, OrderState, OutcomeCode, TaskState
from schemas.robot import EventKind
from tests.dispatcher.harness import Harness, fast_fleet, order


def _planned(window: tuple[float, float] = (0, 300)) -> tuple[Harness, str]:
    h = Harness.make(fast_fleet(2))
    h.all_alive()
    h.submit(order("o1", ("s01", *window)))
    h.tick(0.2)
    rid = h.last_status("o1").tasks[0].robot_id
    assert rid is not None
    return h, rid


def test_window_expired_with_no_robot() -> None:
    """Nobody alive to serve it: unserved, window_expired, and the order says so."""
    h = Harness.make(fast_fleet(2))
    h.submit(order("o1", ("s01", 0, 30)))
    h.tick(31.0)
    st = h.last_status("o1")
    assert st.state == OrderState.FAILED and st.code == OutcomeCode.WINDOW_EXPIRED
    assert st.tasks[0].code == OutcomeCode.WINDOW_EXPIRED and st.tasks[0].reason
    assert st.reason is not None and st.reason.startswith("t0: ")


def test_lost_robot_then_expired_is_robot_lost() -> None:
    """Its robot is lost and nobody else can make it in time: robot_lost names the robot."""
    h, rid = _planned((0, 30))
    for other in h.core.robots:
        if other != rid:
            h.feed(RobotLost(h.now, other))
    h.feed(RobotLost(h.now, rid))
    h.tick(31.0)
    st = h.last_status("o1")
    assert st.state == OrderState.FAILED and st.tasks[0].state == TaskState.UNSERVED
    assert st.code == OutcomeCode.ROBOT_LOST and rid in (st.tasks[0].reason or "")


def test_served_late_says_by_how_much() -> None:
    h, rid = _planned((0, 30))
    h.now = 45.0
    h.event(rid, EventKind.TASK_ARRIVED, "o1", "t0")
    h.event(rid, EventKind.TASK_DONE, "o1", "t0")
    st = h.last_status("o1")
    assert st.state == OrderState.LATE and st.code == OutcomeCode.SERVED_LATE
    assert "15.0 s after the window closed" in (st.tasks[0].reason or "")


def test_cancelled_by_client() -> None:
    h, _ = _planned()
    h._q += 1
    h.feed(CancelRequested(h.now, h._q, CancelRequest(order_id="o1").to_bytes()))
    st = h.last_status("o1")
    assert st.state == OrderState.CANCELLED and st.code == OutcomeCode.CANCELLED_BY_CLIENT
    assert st.tasks[0].code == OutcomeCode.CANCELLED_BY_CLIENT


def test_completed_on_time_has_no_code() -> None:
    h, rid = _planned()
    h.event(rid, EventKind.TASK_ARRIVED, "o1", "t0")
    h.event(rid, EventKind.TASK_DONE, "o1", "t0")
    st = h.last_status("o1")
    assert st.state == OrderState.COMPLETED and st.code is None and st.reason is None
    assert st.tasks[0].code is None


def test_status_carries_acceptance_time() -> None:
    """Clients turn absolute windows back into the submitted relative ones with it."""
    h = Harness.make(fast_fleet(2), now=40.0)
    h.submit(order("o1", ("s01", 5, 300)))
    st = h.last_status("o1")
    assert st.accepted_at == 40.0 and st.tasks[0].window.earliest - st.accepted_at == 5.0


def test_codes_survive_the_journal(tmp_path: Path) -> None:
    """A restarted dispatcher still reports why a task failed."""
    j = Journal(tmp_path / "j.db")
    h = Harness.make(fast_fleet(2), journal=j)
    h.submit(order("o1", ("s01", 0, 30)))
    h.tick(31.0)
    snap = j.load()
    task = snap.orders[0].tasks["t0"]
    assert task.code == OutcomeCode.WINDOW_EXPIRED and task.reason
    assert snap.orders[0].status(0.0).code == OutcomeCode.WINDOW_EXPIRED
    j.close()


def test_open_orders_are_listed_in_fleet_status() -> None:
    """fleet/status lists open orders due first, with their robot and ETA."""
    h, rid = _planned((0, 300))
    h.submit(order("o2", ("s16", 0, 100)))
    h.tick(1.0)
    h.tick(1.0)
    listed = h.fleet[-1].open_orders
    assert [o.order_id for o in listed] == ["o2", "o1"]
    o1 = listed[1]
    assert o1.robots == [rid] and o1.eta is not None and o1.due == 300.0


def test_a_journal_from_before_outcome_codes_opens(tmp_path: Path) -> None:
    """The tasks table of an older journal gains the code and reason columns."""
    import sqlite3

    path = tmp_path / "old.db"
    db = sqlite3.connect(path)
    db.execute("CREATE TABLE tasks (order_id TEXT NOT NULL, task_id TEXT NOT NULL, "
               "pos INTEGER NOT NULL, station TEXT NOT NULL, earliest REAL NOT NULL, "
               "latest REAL NOT NULL, service_time REAL NOT NULL, state TEXT NOT NULL, "
               "robot_id TEXT, eta REAL, arrived_at REAL, started_at REAL, done_at REAL, "
               "at_risk INTEGER NOT NULL, PRIMARY KEY (order_id, task_id))")
    db.execute("INSERT INTO tasks VALUES ('o1','t0',0,'s01',0,30,1,'pending',NULL,NULL,"
               "NULL,NULL,NULL,0)")
    db.commit()
    db.close()
    j = Journal(path)
    assert j.load().orders == []  # the task has no order row; reading it does not fail
    cols = {r[1] for r in sqlite3.connect(path).execute("PRAGMA table_info(tasks)")}
    assert {"code", "reason"} <= cols
    j.close()


def test_fleet_status_lists_the_open_orders_due_first_up_to_its_limit() -> None:
    """Of 150 open orders, the MAX_LISTED_ORDERS due first, in due order; final ones never."""
    from dispatcher.core import open_orders_listed
    from dispatcher.orders import OrderRecord, TaskRecord
    from schemas.fleet import MAX_LISTED_ORDERS
    from schemas.orders import TimeWindow

    recs = []
    for i in range(150):
        rec = OrderRecord(f"o{i:03d}", b"{}", "k", 0.0, 0)
        rec.tasks["t0"] = TaskRecord(f"o{i:03d}", "t0", "s01",
                                     TimeWindow(earliest=0.0, latest=1000.0 - i), 1.0)
        recs.append(rec)
    listed = open_orders_listed(reversed(recs))
    assert MAX_LISTED_ORDERS == 100
    assert [o.order_id for o in listed] == [f"o{i:03d}" for i in range(149, 49, -1)]
    assert listed[0].due == 851.0


def test_the_book_expires_each_pending_task_once_its_window_passes() -> None:
    """The book skips its scan until the first pending window can have passed; a task put
    back to pending after a scan (its robot's plan left it out) still expires on time."""
    from dispatcher.orders import OrderBook, OrderRecord, TaskRecord
    from schemas.orders import TaskState, TimeWindow

    book = OrderBook()
    for oid, latest in (("a", 10.0), ("b", 20.0)):
        rec = OrderRecord(oid, b"{}", "k", 0.0, 0)
        rec.tasks["t0"] = TaskRecord(oid, "t0", "s01", TimeWindow(earliest=0.0, latest=latest),
                                     1.0)
        book.add(rec)
    a, b = book.task("a", "t0"), book.task("b", "t0")
    assert a is not None and b is not None
    book.assign(b, "r1", 5.0)
    assert book.expire(5.0) == []
    assert book.expire(11.0) == [a] and a.state == TaskState.UNSERVED
    book.unassign(b)  # pending again: its window counts from now on
    assert book.expire(19.0) == [] and book.expire(21.0) == [b]
    assert book.expire(100.0) == []
