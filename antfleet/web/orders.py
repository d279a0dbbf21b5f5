"""One order as the dashboard's table shows it, derived from its `OrderStatus` (pure)."""

from __future__ import annotations

from typing import Any

from schemas.common import FleetSeconds
from schemas.orders import OrderState, OrderStatus
from schemas.robot import PlanTask

# An order counts as late when it ends `late` or `failed`, or while open, when its ETA
# or the clock is past the earliest `latest` of its open tasks by more than this
# (the dispatcher's own on-time tolerance: agents step at 10 Hz fleet time).
LATE_TOLERANCE_S = 0.25


def order_row(st: OrderStatus) -> dict[str, Any]:
    """The table row of `st`: tasks with windows, robots, ETA and due (absolute fleet s)."""
    open_tasks = [t for t in st.tasks if not t.state.final]
    etas = [t.eta for t in open_tasks if t.eta is not None]
    dues = [t.window.latest for t in (open_tasks or st.tasks)]
    robots = sorted({t.robot_id for t in st.tasks if t.robot_id})
    return {
        "order_id": st.order_id,
        "state": st.state.value,
        "final": st.state.final,
        "owner": st.owner,
        "accepted_at": st.accepted_at,
        "code": st.code.value if st.code else None,
        "reason": (st.reason or "")[:200] or None,
        "robots": robots,
        "eta": max(etas) if etas else None,
        "due": min(dues) if dues else None,
        "tasks": [{"task_id": t.task_id, "station": t.station, "state": t.state.value,
                   "earliest": t.window.earliest, "latest": t.window.latest,
                   "robot": t.robot_id, "eta": t.eta, "done_at": t.done_at}
                  for t in st.tasks],
    }


def is_late(row: dict[str, Any], now: FleetSeconds) -> bool:
    """Ended late or failed, or still open with its ETA or the clock past its due time."""
    if row["state"] in (OrderState.LATE, OrderState.FAILED):
        return True
    if row["final"] or row["due"] is None:
        return False
    due = float(row["due"]) + LATE_TOLERANCE_S
    return now > due or (row["eta"] is not None and float(row["eta"]) > due)


def next_task(tasks: list[PlanTask], waypoint_index: int,
              current: str | None) -> PlanTask | None:
    """The task a robot works on or goes to next: its current one, else the first ahead."""
    if current is not None:
        for t in tasks:
            if t.task_id == current:
                return t
    ahead = [t for t in tasks if t.waypoint_index >= waypoint_index]
    return min(ahead, key=lambda t: t.waypoint_index) if ahead else None


__all__ = ["LATE_TOLERANCE_S", "is_late", "next_task", "order_row"]
