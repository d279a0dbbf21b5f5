"""antfleet schemas: every bus message, file format and key expression (pydantic v2)."""

from schemas.common import SCHEMA_VERSION, Message, StrictModel
from schemas.config import FleetConfig, default_fleet, load_fleet_config
from schemas.errors import DecodeError, PayloadTooLarge, SchemaError
from schemas.fleet import FleetClock, FleetStatus, MapMessage, RobotSummary, Station
from schemas.keys import FleetKeys, parse_key
from schemas.orders import (
    CancelAccepted,
    CancelRequest,
    Order,
    OrderAccepted,
    OrderRejected,
    OrderState,
    OrderStatus,
    RejectCode,
    TaskSpec,
    TaskState,
    TaskStatus,
    TimeWindow,
)
from schemas.registry import model_for_key
from schemas.robot import (
    Conflict,
    EventKind,
    Plan,
    PlanTask,
    Pose2D,
    RobotEvent,
    RobotMode,
    RobotState,
    Waypoint,
)

__all__ = [
    "SCHEMA_VERSION", "CancelAccepted", "CancelRequest", "Conflict", "DecodeError", "EventKind",
    "FleetClock", "FleetConfig", "FleetKeys", "FleetStatus", "MapMessage", "Message", "Order",
    "OrderAccepted", "OrderRejected", "OrderState", "OrderStatus", "PayloadTooLarge", "Plan",
    "PlanTask", "Pose2D", "RejectCode", "RobotEvent", "RobotMode", "RobotState", "RobotSummary",
    "SchemaError", "Station", "StrictModel", "TaskSpec", "TaskState", "TaskStatus", "TimeWindow",
    "Waypoint", "default_fleet", "load_fleet_config", "model_for_key", "parse_key",
]
