"""Orders and their tasks as the dispatcher tracks them: the order/task state machines.

Task: pending → assigned → arrived → in_service → done | late; pending/assigned →
unserved (window passed with nobody there) | cancelled. A task whose robot is
lost goes back to pending (it is served again by another robot).

Order: accepted → planned (every open task is in a published plan) →
in_progress (a robot reached one of its tasks) → completed (every task done on
time) | late (all served, some after its window) | failed (some task unserved)
| cancelled. The non-final states only move forward, so a replan that
unassigns a task does not take an order back from planned to accepted.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field

from dispatcher.errors import DispatcherError
from schemas.config import DEFAULT_CLIENT
from schemas.orders import (
    OrderState,
    OrderStatus,
    OutcomeCode,
    TaskState,
    TaskStatus,
    TimeWindow,
)

# A start this much past `latest` still counts as on time: agents report times
# from a simulation stepped at 10 Hz fleet time, so they jitter by a step.
ON_TIME_TOLERANCE_S = 0.25
MAX_REASON = 1024  # the status message's text limit

_FORWARD = {OrderState.ACCEPTED: 0, OrderState.PLANNED: 1, OrderState.IN_PROGRESS: 2}


class OrderError(DispatcherError):
    """An operation on the order book names an order or task it does not hold."""


@dataclass
class TaskRecord:
    order_id: str
    task_id: str
    station: str
    window: TimeWindow
    service_time: float = 0.0
    state: TaskState = TaskState.PENDING
    robot_id: str | None = None
    eta: float | None = None
    arrived_at: float | None = None
    started_at: float | None = None
    done_at: float | None = None
    at_risk: bool = False
    # Why it ended other than done on time; `hint` is the latest known cause while it is
    # open (the planner could not place it, its robot was lost), used if it then expires.
    code: OutcomeCode | None = None
    reason: str | None = None
    hint: tuple[OutcomeCode, str] | None = None
    # The robot it was taken from, until another robot's plan carries it: that one may
    # still be driving to it, so nobody else gets it before it confirms a plan without it.
    left: str | None = None

    @property
    def key(self) -> tuple[str, str]:
        return (self.order_id, self.task_id)

    @property
    def committed(self) -> bool:
        """The robot is at the station: the task stays with it when plans change."""
        return self.state in (TaskState.ARRIVED, TaskState.IN_SERVICE)

    def status(self) -> TaskStatus:
        return TaskStatus(
            task_id=self.task_id, station=self.station, window=self.window, state=self.state,
            robot_id=self.robot_id, eta=_fleet(self.eta), arrived_at=_fleet(self.arrived_at),
            done_at=_fleet(self.done_at), code=self.code,
            reason=self.reason[:MAX_REASON] if self.reason else None)


@dataclass
class OrderRecord:
    order_id: str
    raw: bytes
    content_key: str
    accepted_at: float
    priority: int = 0
    state: OrderState = OrderState.ACCEPTED
    reason: str | None = None
    tasks: dict[str, TaskRecord] = field(default_factory=dict)
    owner: str = DEFAULT_CLIENT  # the client that submitted it

    @property
    def code(self) -> OutcomeCode | None:
        """The first failed or late task's code: why the order is not completed on time."""
        for t in self.tasks.values():
            if t.code is not None and t.state != TaskState.DONE:
                return t.code
        return OutcomeCode.CANCELLED_BY_CLIENT if self.state == OrderState.CANCELLED else None

    def outcome_reason(self) -> str | None:
        """One line naming each task that did not end on time, with its reason."""
        if self.state == OrderState.CANCELLED and self.reason:
            return self.reason
        bad = [f"{t.task_id}: {t.reason or t.code}" for t in self.tasks.values()
               if t.code is not None and t.state != TaskState.DONE]
        return "; ".join(bad)[:MAX_REASON] or None

    @property
    def at_risk(self) -> list[str]:
        return [t.task_id for t in self.tasks.values() if t.at_risk]

    def derived_state(self) -> OrderState:
        """The state the tasks imply, never moving back from a later non-final state."""
        if self.state.final:
            return self.state
        tasks = list(self.tasks.values())
        if all(t.state.final for t in tasks):
            if any(t.state in (TaskState.UNSERVED, TaskState.CANCELLED) for t in tasks):
                return OrderState.FAILED
            if any(t.state == TaskState.LATE for t in tasks):
                return OrderState.LATE
            return OrderState.COMPLETED
        if any(t.state in (TaskState.ARRIVED, TaskState.IN_SERVICE, TaskState.DONE,
                           TaskState.LATE) for t in tasks):
            new = OrderState.IN_PROGRESS
        elif all(t.state == TaskState.ASSIGNED for t in tasks if not t.state.final):
            new = OrderState.PLANNED
        else:
            new = OrderState.ACCEPTED
        return new if _FORWARD[new] >= _FORWARD[self.state] else self.state

    def status(self, stamp: float) -> OrderStatus:
        final_bad = self.state in (OrderState.FAILED, OrderState.LATE, OrderState.CANCELLED)
        return OrderStatus(
            stamp=_fleet(stamp) or 0.0, order_id=self.order_id, state=self.state,
            reason=self.outcome_reason() if final_bad else self.reason,
            code=self.code if final_bad else None, accepted_at=_fleet(self.accepted_at),
            owner=self.owner, tasks=[t.status() for t in self.tasks.values()])


def _fleet(t: float | None) -> float | None:
    """Clamp to the FleetSeconds range (a time can be a hair below zero after rounding)."""
    return None if t is None else min(max(t, 0.0), 1e9)


def on_time(task: TaskRecord) -> bool:
    """Service started (or, lacking that, the robot arrived) no later than the window's end."""
    t = task.started_at if task.started_at is not None else task.arrived_at
    if t is None and task.done_at is not None:
        t = task.done_at - task.service_time
    return t is not None and t <= task.window.latest + ON_TIME_TOLERANCE_S


class OrderBook:
    """Every accepted order; the methods return whether an order's status changed."""

    def __init__(self) -> None:
        self._orders: dict[str, OrderRecord] = {}
        # The open ones apart, in acceptance order, and their open tasks counted: intake
        # counted both over every held order at each submission (with 1,000 open and
        # 1,000 final held, 12 ms a submission at 200 robots, profiled).
        self._open: dict[str, OrderRecord] = {}
        self._open_tasks = 0
        self._final: deque[str] = deque()  # final orders still held, oldest first
        # No pending task expires before this fleet time (-inf: not known; scan). Every
        # tick scanned every open task otherwise: 4 ms a tick with 1,000 open.
        self._expires_after = -math.inf

    def note_final(self, order: OrderRecord) -> None:
        """`order` just became final: it joins the queue of those to archive in turn."""
        self._final.append(order.order_id)

    def evict(self, keep: int) -> list[OrderRecord]:
        """Take all but the `keep` latest final orders out of the book; returns them."""
        out = []
        while len(self._final) > keep:
            order = self._orders.pop(self._final.popleft(), None)
            if order is not None:
                out.append(order)
        return out

    def __contains__(self, order_id: object) -> bool:
        return order_id in self._orders

    def __len__(self) -> int:
        return len(self._orders)

    def add(self, order: OrderRecord) -> None:
        if order.order_id in self._orders:
            raise OrderError(f"order {order.order_id!r} is already in the book")
        self._orders[order.order_id] = order
        self._expires_after = -math.inf
        if order.state.final:
            self._final.append(order.order_id)
        else:
            self._open[order.order_id] = order
            self._open_tasks += sum(1 for t in order.tasks.values() if not t.state.final)

    def get(self, order_id: str) -> OrderRecord:
        try:
            return self._orders[order_id]
        except KeyError:
            raise OrderError(f"order {order_id!r} is not known") from None

    def find(self, order_id: str) -> OrderRecord | None:
        return self._orders.get(order_id)

    def task(self, order_id: str, task_id: str) -> TaskRecord | None:
        order = self._orders.get(order_id)
        return None if order is None else order.tasks.get(task_id)

    def orders(self) -> Iterator[OrderRecord]:
        return iter(self._orders.values())

    def open_orders(self) -> Iterator[OrderRecord]:
        """The orders not final yet, in acceptance order."""
        return iter(list(self._open.values()))  # a copy: callers may end orders meanwhile

    def open_tasks(self) -> Iterator[TaskRecord]:
        for o in self.open_orders():
            yield from (t for t in o.tasks.values() if not t.state.final)

    @property
    def open_order_count(self) -> int:
        return len(self._open)

    @property
    def open_task_count(self) -> int:
        return self._open_tasks

    def end(self, task: TaskRecord, state: TaskState, code: OutcomeCode | None,
            reason: str | None) -> None:
        """Make `task` final (`state` must be final): the one way a task ends."""
        if not state.final:
            raise OrderError(f"task {task.task_id!r}: {state.value} is not a final state")
        if not task.state.final and task.order_id in self._open:
            self._open_tasks -= 1
        task.state, task.code, task.reason = state, code, reason

    def refresh(self, order_id: str) -> bool:
        """Recompute the order's state from its tasks; True when it changed."""
        order = self.get(order_id)
        new = order.derived_state()
        if new == order.state:
            return False
        order.state = new
        if new.final:
            self._close(order)
        return True

    def _close(self, order: OrderRecord) -> None:
        if self._open.pop(order.order_id, None) is not None:
            self._open_tasks -= sum(1 for t in order.tasks.values() if not t.state.final)

    # task transitions -------------------------------------------------------------------

    def assign(self, task: TaskRecord, robot_id: str, eta: float | None) -> bool:
        """Put a pending/assigned task on `robot_id`'s plan; True when something changed."""
        if task.state not in (TaskState.PENDING, TaskState.ASSIGNED):
            return False
        changed = task.state != TaskState.ASSIGNED or task.robot_id != robot_id
        task.state, task.robot_id, task.eta = TaskState.ASSIGNED, robot_id, eta
        task.left = None
        return changed

    def unassign(self, task: TaskRecord, lost: bool = False) -> bool:
        """Back to pending (its robot was `lost`, or the new plan leaves it out)."""
        if task.state.final or task.state == TaskState.PENDING:
            return False
        if lost:
            task.hint = (OutcomeCode.ROBOT_LOST, f"robot {task.robot_id} was lost while it "
                         "held this task, and no other robot reached it in time")
        task.left = task.robot_id
        task.state, task.robot_id, task.eta = TaskState.PENDING, None, None
        self._expires_after = -math.inf
        task.arrived_at = task.started_at = None
        return True

    def arrived(self, task: TaskRecord, robot_id: str, t: float) -> bool:
        if task.state.final or task.state in (TaskState.ARRIVED, TaskState.IN_SERVICE):
            return False
        task.state, task.robot_id, task.arrived_at = TaskState.ARRIVED, robot_id, t
        return True

    def started(self, task: TaskRecord, robot_id: str, t: float) -> bool:
        if task.state.final or task.state == TaskState.IN_SERVICE:
            return False
        if task.arrived_at is None:
            task.arrived_at = t
        task.state, task.robot_id, task.started_at = TaskState.IN_SERVICE, robot_id, t
        return True

    def done(self, task: TaskRecord, robot_id: str, t: float) -> bool:
        """Final: done (on time) or late. A task reported done twice stays as it was."""
        if task.state.final:
            return False
        task.robot_id, task.done_at = robot_id, t
        if on_time(task):
            self.end(task, TaskState.DONE, None, None)
        else:
            began = task.started_at if task.started_at is not None else task.arrived_at
            over = f" {began - task.window.latest:.1f} s" if began is not None else ""
            self.end(task, TaskState.LATE, OutcomeCode.SERVED_LATE,
                     f"served by {robot_id}, service began{over} after the window closed")
        return True

    def expire(self, now: float) -> list[TaskRecord]:
        """Pending tasks whose window has passed become unserved."""
        if now <= self._expires_after:
            return []
        out = []
        nxt = math.inf
        for task in self.open_tasks():
            if task.state != TaskState.PENDING:
                continue
            due = task.window.latest + ON_TIME_TOLERANCE_S
            if now > due:
                code, why = task.hint or (
                    OutcomeCode.WINDOW_EXPIRED, "its window closed before any robot got there")
                self.end(task, TaskState.UNSERVED, code, why)
                out.append(task)
            else:
                nxt = min(nxt, due)
        self._expires_after = nxt
        return out

    def cancel(self, order_id: str, reason: str = "cancelled by client") -> OrderRecord:
        order = self.get(order_id)
        for t in order.tasks.values():
            if not t.state.final:
                self.end(t, TaskState.CANCELLED, OutcomeCode.CANCELLED_BY_CLIENT, reason)
        order.state, order.reason = OrderState.CANCELLED, reason
        self._close(order)
        return order

    def counts_by_state(self) -> dict[str, int]:
        counts: dict[str, int] = {}
        for o in self._orders.values():
            counts[o.state.value] = counts.get(o.state.value, 0) + 1
        return counts


__all__ = ["ON_TIME_TOLERANCE_S", "OrderBook", "OrderError", "OrderRecord", "TaskRecord",
           "on_time"]
