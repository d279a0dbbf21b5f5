"""The dashboard's submit form as an `Order` (pure): one task, window relative to acceptance."""

from __future__ import annotations

from typing import Any

from pydantic import ValidationError

from schemas.common import format_errors
from schemas.orders import Order, TaskSpec, TimeWindow


class FormError(ValueError):
    """The form does not make a valid order; shown like a rejection, code `malformed`."""

    code = "malformed"


def order_from_form(form: Any, default_id: str) -> Order:
    """`{"order_id"?, "station", "earliest", "latest", "service"?}` as a one-task order.

    Raises FormError naming the first problem; the dispatcher judges the rest
    (unknown station, infeasible window, ...) and its rejection is shown as it comes."""
    if not isinstance(form, dict):
        raise FormError("the form must be a JSON object")
    oid, station = form.get("order_id") or default_id, form.get("station")
    if not isinstance(station, str) or not station:
        raise FormError("station: give a station name (pick one on the map)")
    try:
        task = TaskSpec(task_id="t1", station=station,
                        window=TimeWindow(earliest=_number(form, "earliest"),
                                          latest=_number(form, "latest")),
                        service_time=_number(form, "service", 0.0))
        return Order(order_id=oid, tasks=[task])
    except ValidationError as exc:
        raise FormError("; ".join(format_errors(exc))) from None


def _number(form: dict[str, Any], name: str, default: float | None = None) -> float:
    value = form.get(name, default)
    if value in (None, "") and default is not None:
        return default
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise FormError(f"{name}: not a number (got {str(value)[:40]!r})") from None


__all__ = ["FormError", "order_from_form"]
