"""Journal writes (`JournalOp`) and records as JSON, for journals that ship them (etcd).

Exactly the fields the SQLite journal keeps, so a batch read back from etcd gives the
core what a SQLite journal would: a task's `hint` and `left` are working state and are
not kept by either. Floats go through JSON's repr, exact both ways.
"""

from __future__ import annotations

import base64
from typing import Any

from dispatcher.journal import (
    JournalError,
    JournalOp,
    SaveEvent,
    SaveMeta,
    SaveOrder,
    SaveOrderState,
    SavePlan,
    SaveTask,
)
from dispatcher.orders import OrderRecord, TaskRecord
from schemas.config import DEFAULT_CLIENT
from schemas.orders import OrderState, OutcomeCode, TaskState, TimeWindow
from schemas.robot import Plan


def task_to_json(t: TaskRecord) -> dict[str, Any]:
    return {"order_id": t.order_id, "task_id": t.task_id, "station": t.station,
            "earliest": t.window.earliest, "latest": t.window.latest,
            "service_time": t.service_time, "state": t.state.value, "robot_id": t.robot_id,
            "eta": t.eta, "arrived_at": t.arrived_at, "started_at": t.started_at,
            "done_at": t.done_at, "at_risk": t.at_risk,
            "code": t.code.value if t.code else None, "reason": t.reason}


def task_from_json(d: dict[str, Any]) -> TaskRecord:
    return TaskRecord(
        d["order_id"], d["task_id"], d["station"],
        TimeWindow(earliest=d["earliest"], latest=d["latest"]), d["service_time"],
        TaskState(d["state"]), d["robot_id"], d["eta"], d["arrived_at"], d["started_at"],
        d["done_at"], bool(d["at_risk"]), OutcomeCode(d["code"]) if d["code"] else None,
        d["reason"])


def order_to_json(o: OrderRecord, with_tasks: bool = True) -> dict[str, Any]:
    d: dict[str, Any] = {
        "order_id": o.order_id, "raw": base64.b64encode(o.raw).decode(),
        "content_key": o.content_key, "accepted_at": o.accepted_at, "priority": o.priority,
        "state": o.state.value, "reason": o.reason, "owner": o.owner}
    if with_tasks:
        d["tasks"] = [task_to_json(t) for t in o.tasks.values()]
    return d


def order_from_json(d: dict[str, Any]) -> OrderRecord:
    rec = OrderRecord(d["order_id"], base64.b64decode(d["raw"]), d["content_key"],
                      d["accepted_at"], d["priority"], OrderState(d["state"]), d["reason"],
                      owner=d.get("owner") or DEFAULT_CLIENT)
    rec.tasks = {t.task_id: t for t in map(task_from_json, d.get("tasks", ()))}
    return rec


def op_to_json(op: JournalOp) -> dict[str, Any]:
    if isinstance(op, SaveOrder):
        return {"op": "order", "order": order_to_json(op.order)}
    if isinstance(op, SaveTask):
        return {"op": "task", "task": task_to_json(op.task)}
    if isinstance(op, SaveOrderState):
        return {"op": "order_state", "order_id": op.order_id, "state": op.state.value,
                "reason": op.reason}
    if isinstance(op, SavePlan):
        return {"op": "plan", "plan": op.plan.model_dump(mode="json")}
    if isinstance(op, SaveEvent):
        return {"op": "event", "robot_id": op.robot_id, "kind": op.kind,
                "order_id": op.order_id, "task_id": op.task_id, "stamp": op.stamp}
    return {"op": "meta", "key": op.key, "value": op.value}


def op_from_json(d: dict[str, Any]) -> JournalOp:
    """The op `d` encodes; JournalError naming the op and field when it cannot be read."""
    kind = d.get("op")
    try:
        if kind == "order":
            return SaveOrder(order_from_json(d["order"]))
        if kind == "task":
            return SaveTask(task_from_json(d["task"]))
        if kind == "order_state":
            return SaveOrderState(d["order_id"], OrderState(d["state"]), d["reason"])
        if kind == "plan":
            return SavePlan(Plan.model_validate(d["plan"]))
        if kind == "event":
            return SaveEvent(d["robot_id"], d["kind"], d["order_id"], d["task_id"],
                             float(d["stamp"]))
        if kind == "meta":
            return SaveMeta(str(d["key"]), str(d["value"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise JournalError(f"journal op {kind!r} is unreadable: {type(exc).__name__} "
                           f"{exc}") from None
    raise JournalError(f"journal op {kind!r} is unknown")


__all__ = ["op_from_json", "op_to_json", "order_from_json", "order_to_json",
           "task_from_json", "task_to_json"]
