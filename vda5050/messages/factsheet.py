"""The parts of the `factsheet` message (6.15) that the bridge checks or sends.

typeSpecification, physicalParameters, protocolFeatures and agvGeometry.envelopes2d are
modelled as the spec has them; protocolLimits and loadSpecification only loosely (kept,
so a factsheet we send stays schema-valid); vehicleConfig, wheel definitions and 3D
envelopes are accepted and ignored. The schema requires only version, manufacturer
and serialNumber of the header, and protocolLimits, protocolFeatures, agvGeometry and
loadSpecification of the rest: a factsheet without the last four is still read here.
"""

from __future__ import annotations

from enum import StrEnum

from pydantic import JsonValue

from vda5050.messages.common import BlockingType, Decodable, NonNegative, UInt32, VdaModel


class AgvKinematic(StrEnum):
    DIFF = "DIFF"
    OMNI = "OMNI"
    THREEWHEEL = "THREEWHEEL"


class AgvClass(StrEnum):
    FORKLIFT = "FORKLIFT"
    CONVEYOR = "CONVEYOR"
    TUGGER = "TUGGER"
    CARRIER = "CARRIER"


class ActionScope(StrEnum):
    INSTANT = "INSTANT"
    NODE = "NODE"
    EDGE = "EDGE"


class Support(StrEnum):
    SUPPORTED = "SUPPORTED"
    REQUIRED = "REQUIRED"


class ValueDataType(StrEnum):
    BOOL = "BOOL"
    NUMBER = "NUMBER"
    INTEGER = "INTEGER"
    FLOAT = "FLOAT"
    STRING = "STRING"
    OBJECT = "OBJECT"
    ARRAY = "ARRAY"


class TypeSpecification(VdaModel):
    seriesName: str
    seriesDescription: str | None = None
    agvKinematic: AgvKinematic
    agvClass: AgvClass
    maxLoadMass: NonNegative
    # The spec calls the values examples, the schema makes them an enum: kept as text.
    localizationTypes: list[str]
    navigationTypes: list[str]


class PhysicalParameters(VdaModel):
    speedMin: float
    speedMax: float
    angularSpeedMin: float | None = None
    angularSpeedMax: float | None = None
    accelerationMax: float
    decelerationMax: float
    heightMin: float | None = None
    heightMax: float
    width: float
    length: float


class OptionalParameter(VdaModel):
    parameter: str
    support: Support
    description: str | None = None


class AgvActionParameter(VdaModel):
    key: str
    valueDataType: ValueDataType
    description: str | None = None
    isOptional: bool | None = None


class AgvAction(VdaModel):
    actionType: str
    actionDescription: str | None = None
    actionScopes: list[ActionScope]
    actionParameters: list[AgvActionParameter] | None = None
    resultDescription: str | None = None
    blockingTypes: list[BlockingType] | None = None


class ProtocolFeatures(VdaModel):
    optionalParameters: list[OptionalParameter]
    agvActions: list[AgvAction]


class PolygonPoint(VdaModel):
    x: float
    y: float


class Envelope2d(VdaModel):
    """An outline in the AGV's frame (x forward); closed, not self-intersecting."""

    set: str
    polygonPoints: list[PolygonPoint]
    description: str | None = None


class AgvGeometry(VdaModel):
    envelopes2d: list[Envelope2d] | None = None


class MaxStringLens(VdaModel):
    msgLen: UInt32 | None = None
    topicSerialLen: UInt32 | None = None
    topicElemLen: UInt32 | None = None
    idLen: UInt32 | None = None
    idNumericalOnly: bool | None = None
    enumLen: UInt32 | None = None
    loadIdLen: UInt32 | None = None


class Timing(VdaModel):
    minOrderInterval: float
    minStateInterval: float
    defaultStateInterval: float | None = None
    visualizationInterval: float | None = None


class ProtocolLimits(VdaModel):
    """Zero or absent: no limit. maxArrayLens's keys are dotted (`order.nodes`)."""

    maxStringLens: MaxStringLens
    maxArrayLens: dict[str, UInt32]
    timing: Timing


class LoadSpecification(VdaModel):
    loadPositions: list[str] | None = None
    loadSets: list[dict[str, JsonValue]] | None = None


class Factsheet(Decodable):
    headerId: UInt32 | None = None
    timestamp: str | None = None
    version: str
    manufacturer: str
    serialNumber: str
    typeSpecification: TypeSpecification
    physicalParameters: PhysicalParameters
    protocolLimits: ProtocolLimits | None = None
    protocolFeatures: ProtocolFeatures | None = None
    agvGeometry: AgvGeometry | None = None
    loadSpecification: LoadSpecification | None = None


__all__ = [
    "ActionScope", "AgvAction", "AgvActionParameter", "AgvClass", "AgvGeometry", "AgvKinematic",
    "Envelope2d", "Factsheet", "LoadSpecification", "MaxStringLens", "OptionalParameter",
    "PhysicalParameters", "PolygonPoint", "ProtocolFeatures", "ProtocolLimits", "Support",
    "Timing", "TypeSpecification", "ValueDataType",
]
