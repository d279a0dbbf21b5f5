"""The order book's open index: the open orders (in acceptance order) and the open-task
count stay what a scan of every held order says, whatever the transitions."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dispatcher.orders import OrderBook, OrderError, OrderRecord, TaskRecord
from schemas.orders import OrderState, TaskState, TimeWindow

OPS = ("add", "assign", "unassign", "arrive", "done", "expire", "cancel", "evict")


def _order(i: int, n_tasks: int) -> OrderRecord:
    rec = OrderRecord(f"o{i}", b"{}", f"k{i}", float(i))
    for j in range(n_tasks):
        rec.tasks[f"t{j}"] = TaskRecord(rec.order_id, f"t{j}", "s01",
                                        TimeWindow(earliest=0.0, latest=10.0 + 5 * j), 1.0)
    return rec


def _scan(book: OrderBook) -> tuple[list[str], int]:
    """What the index must agree with: every held order, looked at one by one."""
    held = [book.get(oid) for oid in list(book._orders)]
    open_ = [o for o in held if not o.state.final]
    return ([o.order_id for o in open_],
            sum(1 for o in open_ for t in o.tasks.values() if not t.state.final))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(OPS), st.integers(0, 30), st.integers(1, 3)),
                max_size=60))
def test_the_open_index_matches_a_scan(ops: list[tuple[str, int, int]]) -> None:
    book, added, now = OrderBook(), 0, 0.0
    for op, k, n in ops:
        now += 1.0
        ids = list(book._orders)
        pick = book.get(ids[k % len(ids)]) if ids else None
        task = next(iter(pick.tasks.values()), None) if pick is not None else None
        if op == "add":
            book.add(_order(added, n))
            added += 1
        elif pick is None or task is None:
            continue
        elif op == "assign":
            book.assign(task, "r1", now)
        elif op == "unassign":
            book.unassign(task)
        elif op == "arrive":
            book.arrived(task, "r1", now)
        elif op == "done":
            book.done(task, "r1", now)
        elif op == "expire":
            book.expire(now)
        elif op == "cancel" and not pick.state.final:
            book.cancel(pick.order_id)
        elif op == "evict":
            book.evict(keep=n)
        for oid in list(book._orders):  # as the core does for the orders it changed
            if book.refresh(oid) and book.get(oid).state.final:
                book.note_final(book.get(oid))
        if op == "cancel" and pick is not None and pick.order_id not in book._final:
            book.note_final(pick)
        order_ids, tasks = _scan(book)
        assert [o.order_id for o in book.open_orders()] == order_ids
        assert book.open_order_count == len(order_ids)
        assert book.open_task_count == tasks


def test_a_task_ends_only_in_a_final_state() -> None:
    book = OrderBook()
    rec = _order(0, 1)
    book.add(rec)
    with pytest.raises(OrderError, match="not a final state"):
        book.end(rec.tasks["t0"], TaskState.ASSIGNED, None, None)
    book.end(rec.tasks["t0"], TaskState.UNSERVED, None, "test")
    book.end(rec.tasks["t0"], TaskState.UNSERVED, None, "again")  # counted once
    assert book.open_task_count == 0
    assert book.refresh("o0") and rec.state == OrderState.FAILED
    assert book.open_order_count == 0


def test_a_restored_final_order_is_not_open() -> None:
    book = OrderBook()
    rec = _order(0, 2)
    for t in rec.tasks.values():
        t.state = TaskState.DONE
    rec.state = OrderState.COMPLETED
    book.add(rec)
    book.add(_order(1, 2))
    assert [o.order_id for o in book.open_orders()] == ["o1"]
    assert book.open_task_count == 2
