"""Base model, header, enums and the objects order, instantActions and state share.

Field names are the spec's (camelCase, VDA 5050 2.1.0 section 6), so a model reads
like its table. Unknown fields are ignored, not refused: the official schemas allow
additional properties and vendors add their own. Optional fields are `None` and left
out of the JSON (`to_bytes`), since the schemas allow no `null`.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated, ClassVar, Self

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    JsonValue,
    StringConstraints,
    ValidationError,
)

from schemas.common import format_errors
from vda5050.errors import PayloadTooLarge, VdaDecodeError

VERSION = "2.1.0"
UINT32_MAX = 2**32 - 1
# Largest payload parsed: an order or a state with a long horizon stays far below it.
MAX_PAYLOAD_BYTES = 1024 * 1024
MAX_STRING = 4096
PI_BOUND = 3.14159265359  # the schemas' bound on angles (a little above math.pi)

UInt32 = Annotated[int, Field(ge=0, le=UINT32_MAX)]
Angle = Annotated[float, Field(ge=-PI_BOUND, le=PI_BOUND)]
NonNegative = Annotated[float, Field(ge=0.0)]
# RFC 3339 date-time (the schemas' `format: date-time`); the spec writes UTC with `Z`.
Timestamp = Annotated[
    str,
    StringConstraints(
        pattern=r"^\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2}(\.\d+)?(Z|z|[+-]\d{2}:\d{2})$"),
]


class VdaModel(BaseModel):
    """Strict types (no `"5"` for 5), finite numbers, immutable; extra fields ignored."""

    model_config = ConfigDict(
        strict=True,
        extra="ignore",
        frozen=True,
        allow_inf_nan=False,
        str_max_length=MAX_STRING,
    )


class Decodable(VdaModel):
    """A top-level message: JSON bytes in and out, bounded and never raising foreign errors."""

    max_payload_bytes: ClassVar[int] = MAX_PAYLOAD_BYTES

    def to_bytes(self) -> bytes:
        """Compact JSON without the unset optional fields."""
        return self.model_dump_json(exclude_none=True).encode()

    @classmethod
    def from_bytes(cls, payload: bytes | bytearray | memoryview) -> Self:
        """Decode an untrusted payload; any failure is a `VdaDecodeError` naming the field."""
        data = bytes(payload)
        if len(data) > cls.max_payload_bytes:
            raise PayloadTooLarge(len(data), cls.max_payload_bytes, cls.__name__)
        try:
            return cls.model_validate_json(data)
        except ValidationError as exc:
            raise VdaDecodeError(cls.__name__, format_errors(exc)) from None
        except (RecursionError, MemoryError, ValueError, UnicodeError) as exc:
            raise VdaDecodeError(
                cls.__name__, [f"<document>: cannot be parsed ({type(exc).__name__})"]) from None


class Header(Decodable):
    """The protocol header every message starts with (6.4); not an object of its own."""

    headerId: UInt32
    timestamp: Timestamp
    version: str
    manufacturer: str
    serialNumber: str


class BlockingType(StrEnum):
    NONE = "NONE"
    SOFT = "SOFT"
    HARD = "HARD"


def _not_null(value: JsonValue) -> JsonValue:
    if value is None:
        raise ValueError("must be an array, boolean, number, string or object, not null")
    return value


class ActionParameter(VdaModel):
    """A key-value pair (7.2); the value any JSON value but null."""

    key: str
    value: Annotated[JsonValue, AfterValidator(_not_null)]


class Action(VdaModel):
    actionType: str
    actionId: str
    actionDescription: str | None = None
    blockingType: BlockingType
    actionParameters: list[ActionParameter] | None = None


class NodePosition(VdaModel):
    x: float
    y: float
    theta: Angle | None = None
    allowedDeviationXY: NonNegative | None = None
    allowedDeviationTheta: Angle | None = None
    mapId: str
    mapDescription: str | None = None


class ControlPoint(VdaModel):
    x: float
    y: float
    weight: NonNegative | None = None


class Trajectory(VdaModel):
    """A NURBS; knotVector has len(controlPoints) + degree + 1 values in [0, 1]."""

    degree: Annotated[int, Field(ge=1)]
    knotVector: list[Annotated[float, Field(ge=0.0, le=1.0)]]
    controlPoints: list[ControlPoint]


__all__ = [
    "MAX_PAYLOAD_BYTES", "UINT32_MAX", "VERSION", "Action", "ActionParameter", "Angle",
    "BlockingType", "ControlPoint", "Decodable", "Header", "NodePosition",
    "Timestamp", "Trajectory", "UInt32", "VdaModel",
]
