"""Exception tree of the vda5050 package: every failure it reports is a `VdaError`."""

from __future__ import annotations


class VdaError(Exception):
    """Base of every error raised by the VDA 5050 models and mappings."""


class VdaDecodeError(VdaError):
    """A payload is not a valid message; `problems` has one `field.path: what` line each."""

    def __init__(self, what: str, problems: list[str]) -> None:
        super().__init__(f"{what}: " + "; ".join(problems))
        self.what = what
        self.problems = problems


class PayloadTooLarge(VdaDecodeError):
    """A payload exceeds the size accepted for its message type (checked before parsing)."""

    def __init__(self, size: int, limit: int, what: str) -> None:
        super().__init__(what, [f"<document>: {size} bytes exceed the limit of {limit} bytes"])
        self.size = size
        self.limit = limit


class TopicError(VdaError):
    """A topic or one of its levels is not `uagv/v2/<manufacturer>/<serialNumber>/<topic>`."""


class PlanNotMappable(VdaError):
    """A plan cannot become an order (no waypoints, a base end past its end)."""


class BaseChanged(VdaError):
    """A new plan does not continue the released base: cancelOrder and a new order are due.

    `reason` says where the plan leaves the base (VDA 5050 2.1.0, 6.6.2-6.6.3)."""

    def __init__(self, order_id: str, reason: str) -> None:
        super().__init__(f"order {order_id!r}: {reason}")
        self.order_id = order_id
        self.reason = reason


class PositionUnknown(VdaError):
    """A state carries no initialised `agvPosition`, so there is no pose to report."""


__all__ = [
    "BaseChanged", "PayloadTooLarge", "PlanNotMappable", "PositionUnknown", "TopicError",
    "VdaDecodeError", "VdaError",
]
