"""The `state` message, AGV to master control (6.10.6)."""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated

from pydantic import Field

from vda5050.messages.common import (
    Header,
    NodePosition,
    NonNegative,
    Trajectory,
    UInt32,
    VdaModel,
)


class MapStatus(StrEnum):
    ENABLED = "ENABLED"
    DISABLED = "DISABLED"


class OperatingMode(StrEnum):
    AUTOMATIC = "AUTOMATIC"
    SEMIAUTOMATIC = "SEMIAUTOMATIC"
    MANUAL = "MANUAL"
    SERVICE = "SERVICE"
    TEACHIN = "TEACHIN"


class ActionStatus(StrEnum):
    """Table 2. PAUSED is in the spec but missing from the 2.1.0 state.schema's enum."""

    WAITING = "WAITING"
    INITIALIZING = "INITIALIZING"
    RUNNING = "RUNNING"
    PAUSED = "PAUSED"
    FINISHED = "FINISHED"
    FAILED = "FAILED"


class ErrorLevel(StrEnum):
    WARNING = "WARNING"
    FATAL = "FATAL"


class InfoLevel(StrEnum):
    DEBUG = "DEBUG"
    INFO = "INFO"


class EStop(StrEnum):
    AUTOACK = "AUTOACK"
    MANUAL = "MANUAL"
    REMOTE = "REMOTE"
    NONE = "NONE"


class AgvMap(VdaModel):
    """An entry of `maps` (the spec's `map` object)."""

    mapId: str
    mapVersion: str
    mapDescription: str | None = None
    mapStatus: MapStatus


class NodeState(VdaModel):
    nodeId: str
    sequenceId: UInt32
    nodeDescription: str | None = None
    released: bool
    nodePosition: NodePosition | None = None


class EdgeState(VdaModel):
    edgeId: str
    sequenceId: UInt32
    edgeDescription: str | None = None
    released: bool
    trajectory: Trajectory | None = None


class AgvPosition(VdaModel):
    x: float
    y: float
    # The spec's range is [-pi, pi]; the schema sets none, and a pose is wrapped on use.
    theta: float
    mapId: str
    mapDescription: str | None = None
    positionInitialized: bool
    localizationScore: Annotated[float, Field(ge=0.0, le=1.0)] | None = None
    deviationRange: float | None = None


class Velocity(VdaModel):
    vx: float | None = None
    vy: float | None = None
    omega: float | None = None


class BoundingBoxReference(VdaModel):
    x: float
    y: float
    z: float
    theta: float | None = None


class LoadDimensions(VdaModel):
    length: float
    width: float
    height: float | None = None


class Load(VdaModel):
    loadId: str | None = None
    loadType: str | None = None
    loadPosition: str | None = None
    boundingBoxReference: BoundingBoxReference | None = None
    loadDimensions: LoadDimensions | None = None
    weight: NonNegative | None = None


class ActionState(VdaModel):
    actionId: str
    actionType: str | None = None
    actionDescription: str | None = None
    actionStatus: ActionStatus
    resultDescription: str | None = None


class BatteryState(VdaModel):
    """batteryHealth is int8 and reach uint32 in the spec, numbers in the schema: floats here."""

    batteryCharge: float
    batteryVoltage: float | None = None
    batteryHealth: Annotated[float, Field(ge=0.0, le=100.0)] | None = None
    charging: bool
    reach: NonNegative | None = None


class ErrorReference(VdaModel):
    referenceKey: str
    referenceValue: str


class Error(VdaModel):
    """An entry of `errors` (the spec's `error` object)."""

    errorType: str
    errorReferences: list[ErrorReference] | None = None
    errorDescription: str | None = None
    errorHint: str | None = None
    errorLevel: ErrorLevel


class InfoReference(VdaModel):
    referenceKey: str
    referenceValue: str


class Info(VdaModel):
    """An entry of `information` (the spec's `info` object)."""

    infoType: str
    infoReferences: list[InfoReference] | None = None
    infoDescription: str | None = None
    infoLevel: InfoLevel


class SafetyState(VdaModel):
    eStop: EStop
    fieldViolation: bool


class State(Header):
    maps: list[AgvMap] | None = None
    orderId: str
    orderUpdateId: UInt32
    zoneSetId: str | None = None
    lastNodeId: str
    lastNodeSequenceId: UInt32
    driving: bool
    paused: bool | None = None
    newBaseRequest: bool | None = None
    distanceSinceLastNode: float | None = None
    operatingMode: OperatingMode
    nodeStates: list[NodeState]
    edgeStates: list[EdgeState]
    agvPosition: AgvPosition | None = None
    velocity: Velocity | None = None
    loads: list[Load] | None = None
    actionStates: list[ActionState]
    batteryState: BatteryState
    errors: list[Error]
    information: list[Info] | None = None
    safetyState: SafetyState


__all__ = [
    "ActionState", "ActionStatus", "AgvMap", "AgvPosition", "BatteryState",
    "BoundingBoxReference", "EStop", "EdgeState", "Error", "ErrorLevel", "ErrorReference",
    "Info", "InfoLevel", "InfoReference", "Load", "LoadDimensions", "MapStatus", "NodeState",
    "OperatingMode", "SafetyState", "State", "Velocity",
]
