"""Pydantic v2 models of the VDA 5050 2.1.0 messages, field names as the spec writes them."""

from vda5050.messages.common import (
    VERSION,
    Action,
    ActionParameter,
    BlockingType,
    ControlPoint,
    Decodable,
    Header,
    NodePosition,
    Trajectory,
)
from vda5050.messages.connection import Connection, ConnectionState
from vda5050.messages.factsheet import (
    ActionScope,
    AgvAction,
    AgvGeometry,
    AgvKinematic,
    Envelope2d,
    Factsheet,
    PhysicalParameters,
    PolygonPoint,
    ProtocolFeatures,
    TypeSpecification,
)
from vda5050.messages.instant_actions import InstantActions
from vda5050.messages.order import Corridor, Edge, Node, Order, OrientationType
from vda5050.messages.state import (
    ActionState,
    ActionStatus,
    AgvPosition,
    BatteryState,
    EdgeState,
    Error,
    ErrorLevel,
    ErrorReference,
    EStop,
    Info,
    Load,
    NodeState,
    OperatingMode,
    SafetyState,
    State,
    Velocity,
)

__all__ = [
    "VERSION", "Action", "ActionParameter", "ActionScope", "ActionState", "ActionStatus",
    "AgvAction", "AgvGeometry", "AgvKinematic", "AgvPosition", "BatteryState", "BlockingType",
    "Connection", "ConnectionState", "ControlPoint", "Corridor", "Decodable", "EStop", "Edge",
    "EdgeState", "Envelope2d", "Error", "ErrorLevel", "ErrorReference", "Factsheet", "Header",
    "Info", "InstantActions", "Load", "Node", "NodePosition", "NodeState", "OperatingMode",
    "Order", "OrientationType", "PhysicalParameters", "PolygonPoint", "ProtocolFeatures",
    "SafetyState", "State", "Trajectory", "TypeSpecification", "Velocity",
]
