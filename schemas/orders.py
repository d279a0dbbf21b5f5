"""Orders, their intake replies and their status as the dispatcher publishes it."""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated, Self

from pydantic import Field, field_validator, model_validator

from schemas.common import FleetSeconds, Id, Message, NonNegative, StrictModel, Text

MAX_TASKS_PER_ORDER = 50
RESERVED_ORDER_IDS = frozenset({"submit", "cancel"})  # see Order._not_reserved
MAX_SERVICE_SECONDS = 3600.0


class TimeWindow(StrictModel):
    """`[earliest, latest]` in fleet s; relative to acceptance unless the order is absolute."""

    earliest: FleetSeconds
    latest: FleetSeconds

    @model_validator(mode="after")
    def _ordered(self) -> Self:
        if self.earliest > self.latest:
            raise ValueError(
                f"earliest ({self.earliest:g}) must be <= latest ({self.latest:g})"
            )
        return self

    def shifted(self, offset: float) -> TimeWindow:
        """The same window moved by `offset` seconds."""
        return TimeWindow(earliest=self.earliest + offset, latest=self.latest + offset)


class TaskSpec(StrictModel):
    """One task of an order: be at `station` inside `window`, then serve for `service_time`."""

    task_id: Id
    station: Id
    window: TimeWindow
    service_time: Annotated[float, Field(ge=0.0, le=MAX_SERVICE_SECONDS, allow_inf_nan=False)] = 0.0


class Order(Message):
    """A client's order: one or more tasks with time windows."""

    order_id: Id
    tasks: Annotated[list[TaskSpec], Field(min_length=1, max_length=MAX_TASKS_PER_ORDER)]
    absolute_time: bool = False
    priority: Annotated[int, Field(ge=0, le=10)] = 0

    @field_validator("order_id")
    @classmethod
    def _not_reserved(cls, v: str) -> str:
        if v in RESERVED_ORDER_IDS:
            # orders/<id>/status would be orders/submit/status: a submission key
            raise ValueError(f"{v!r} is reserved (its status key is a submission key)")
        return v

    @model_validator(mode="after")
    def _unique_tasks(self) -> Self:
        seen: set[str] = set()
        for task in self.tasks:
            if task.task_id in seen:
                raise ValueError(f"task_id {task.task_id!r} appears more than once")
            seen.add(task.task_id)
        return self

    def content_key(self) -> str:
        """Canonical content, ignoring the stamp, for idempotent resubmission."""
        return self.model_dump_json(exclude={"stamp"})


class OrderFile(StrictModel):
    """An order file holding several orders (a single `Order` document is accepted too)."""

    orders: Annotated[list[Order], Field(min_length=1, max_length=1000)]


class RejectCode(StrEnum):
    """Why an order or a cancel was refused."""

    MALFORMED = "malformed"
    FORBIDDEN = "forbidden"  # this client may not do that (not listed, not the order's owner)
    TOO_LARGE = "too_large"
    UNKNOWN_STATION = "unknown_station"
    UNREACHABLE_STATION = "unreachable_station"
    WINDOW_PAST = "window_past"
    INFEASIBLE_WINDOW = "infeasible_window"
    DUPLICATE_ID = "duplicate_id"
    CAPACITY = "capacity"
    UNKNOWN_ORDER = "unknown_order"
    ALREADY_FINAL = "already_final"
    INTERNAL = "internal"


class OutcomeCode(StrEnum):
    """Why a task or an order ended other than done on time (or why it is at risk)."""

    WINDOW_EXPIRED = "window_expired"  # its window closed before any robot got there
    UNREACHABLE = "unreachable"  # no robot has a path to the station
    NOT_SCHEDULABLE = "not_schedulable"  # no robot could fit it among the other windows
    ROBOT_LOST = "robot_lost"  # the robot serving it dropped out and no other made it in time
    SERVED_LATE = "served_late"  # served, but service started after the window's latest
    CANCELLED_BY_CLIENT = "cancelled_by_client"


class OrderState(StrEnum):
    """The order state machine: accepted → planned → in_progress → a final state."""

    REJECTED = "rejected"
    ACCEPTED = "accepted"
    PLANNED = "planned"
    IN_PROGRESS = "in_progress"
    COMPLETED = "completed"
    LATE = "late"
    FAILED = "failed"
    CANCELLED = "cancelled"

    @property
    def final(self) -> bool:
        return self in _FINAL_ORDER_STATES


_FINAL_ORDER_STATES = frozenset(
    {OrderState.REJECTED, OrderState.COMPLETED, OrderState.LATE, OrderState.FAILED,
     OrderState.CANCELLED}
)


class TaskState(StrEnum):
    """Life of one task inside an order."""

    PENDING = "pending"
    ASSIGNED = "assigned"
    ARRIVED = "arrived"
    IN_SERVICE = "in_service"
    DONE = "done"
    LATE = "late"
    UNSERVED = "unserved"
    CANCELLED = "cancelled"

    @property
    def final(self) -> bool:
        return self in (TaskState.DONE, TaskState.LATE, TaskState.UNSERVED, TaskState.CANCELLED)


class OrderAccepted(Message):
    """Positive reply to `orders/submit`."""

    order_id: Id
    accepted_at: FleetSeconds
    duplicate: bool = False
    at_risk: Annotated[list[Id], Field(max_length=MAX_TASKS_PER_ORDER)] = []
    state: OrderState | None = None  # the order's state now (a duplicate may be far along)


class OrderRejected(Message):
    """Error reply to `orders/submit` or `orders/cancel`."""

    order_id: Id | None = None
    code: RejectCode
    message: Text


class CancelRequest(Message):
    """Payload of `orders/cancel`."""

    order_id: Id


class CancelAccepted(Message):
    """Positive reply to `orders/cancel`."""

    order_id: Id
    state: OrderState


class TaskStatus(StrictModel):
    """One task as the dispatcher sees it; the window is absolute fleet time."""

    task_id: Id
    station: Id
    window: TimeWindow
    state: TaskState
    robot_id: Id | None = None
    eta: FleetSeconds | None = None
    arrived_at: FleetSeconds | None = None
    done_at: FleetSeconds | None = None
    code: OutcomeCode | None = None
    reason: Text | None = None


class OrderStatus(Message):
    """Published on `orders/<order_id>/status` on every change, and for every submission."""

    order_id: Id
    state: OrderState
    reason: Text | None = None
    code: RejectCode | OutcomeCode | None = None
    # When the dispatcher accepted it: task windows minus this are the windows as submitted.
    accepted_at: FleetSeconds | None = None
    owner: Id | None = None
    """The client that submitted it (the last chunk of its submit key)."""
    tasks: Annotated[list[TaskStatus], Field(max_length=MAX_TASKS_PER_ORDER)] = []


__all__ = [
    "CancelAccepted", "CancelRequest", "NonNegative", "Order", "OrderAccepted", "OrderFile",
    "OrderRejected", "OrderState", "OrderStatus", "OutcomeCode", "RejectCode", "TaskSpec",
    "TaskState", "TaskStatus", "TimeWindow",
]
