"""The `order` message, master control to AGV (6.6.6)."""

from __future__ import annotations

from enum import StrEnum

from vda5050.messages.common import (
    Action,
    Angle,
    Header,
    NodePosition,
    NonNegative,
    Trajectory,
    UInt32,
    VdaModel,
)


class OrientationType(StrEnum):
    GLOBAL = "GLOBAL"
    TANGENTIAL = "TANGENTIAL"


class CorridorRefPoint(StrEnum):
    KINEMATICCENTER = "KINEMATICCENTER"
    CONTOUR = "CONTOUR"


class Corridor(VdaModel):
    leftWidth: NonNegative
    rightWidth: NonNegative
    corridorRefPoint: CorridorRefPoint | None = None


class Node(VdaModel):
    nodeId: str
    sequenceId: UInt32
    nodeDescription: str | None = None
    released: bool
    nodePosition: NodePosition | None = None
    actions: list[Action]


class Edge(VdaModel):
    edgeId: str
    sequenceId: UInt32
    edgeDescription: str | None = None
    released: bool
    startNodeId: str
    endNodeId: str
    maxSpeed: float | None = None
    maxHeight: float | None = None
    minHeight: float | None = None
    orientation: Angle | None = None
    orientationType: OrientationType | None = None
    direction: str | None = None
    rotationAllowed: bool | None = None
    maxRotationSpeed: float | None = None
    trajectory: Trajectory | None = None
    length: float | None = None
    corridor: Corridor | None = None
    actions: list[Action]


class Order(Header):
    """Nodes and edges in driving order; `released` ones are the base, the rest the horizon."""

    orderId: str
    orderUpdateId: UInt32
    zoneSetId: str | None = None
    nodes: list[Node]
    edges: list[Edge]


__all__ = ["Corridor", "CorridorRefPoint", "Edge", "Node", "Order", "OrientationType"]
