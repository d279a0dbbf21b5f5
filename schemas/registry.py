"""Which model each key of the bus contract carries (for decoding and for MCAP schemas)."""

from __future__ import annotations

from pydantic import BaseModel

from schemas.common import Message
from schemas.fleet import FleetStatus, MapMessage
from schemas.keys import parse_key
from schemas.orders import CancelRequest, Order, OrderStatus
from schemas.robot import PauseReply, PauseRequest, Plan, RobotEvent, RobotState

MODEL_BY_KIND: dict[str, type[Message]] = {
    "orders_submit": Order,
    "orders_cancel": CancelRequest,
    "order_status": OrderStatus,
    "robot_plan": Plan,
    "robot_state": RobotState,
    "robot_events": RobotEvent,
    "robot_pause": PauseRequest,
    "fleet_status": FleetStatus,
    "map": MapMessage,
}
"""Keys whose payload is a model; liveliness keys (`*_alive`) carry none."""


def model_for_key(key: str) -> type[Message] | None:
    """The model published on a concrete `key`, or None (unknown key or liveliness)."""
    parsed = parse_key(key)
    if parsed is None:
        return None
    return MODEL_BY_KIND.get(parsed.kind)


def all_models() -> dict[str, type[BaseModel]]:
    """Every model with an exported JSON Schema, by name."""
    from schemas.config import FleetConfig
    from schemas.mapspec import MapFile
    from schemas.orders import (
        CancelAccepted,
        OrderAccepted,
        OrderFile,
        OrderRejected,
    )

    models: list[type[BaseModel]] = [
        *MODEL_BY_KIND.values(), OrderAccepted, OrderRejected, CancelAccepted, OrderFile,
        PauseReply, FleetConfig, MapFile,
    ]
    return {m.__name__: m for m in models}


__all__ = ["MODEL_BY_KIND", "all_models", "model_for_key"]
