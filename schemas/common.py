"""Base models, field types and limits shared by every message and file."""

from __future__ import annotations

import json
from typing import Annotated, ClassVar, Literal, Self

from pydantic import BaseModel, ConfigDict, Field, StringConstraints, ValidationError

from schemas.errors import DecodeError, PayloadTooLarge

SCHEMA_VERSION: Literal[1] = 1
ID_PATTERN = r"^[A-Za-z0-9_.-]+$"
ID_MAX_LENGTH = 64
# Largest payload accepted for an ordinary message; the map message raises its own limit.
MAX_PAYLOAD_BYTES = 256 * 1024
MAX_TEXT = 1024

Id = Annotated[
    str,
    StringConstraints(min_length=1, max_length=ID_MAX_LENGTH, pattern=ID_PATTERN),
]
"""An entity id: one Zenoh key chunk, so no `/ * $ ? #` and no spaces."""

Text = Annotated[str, StringConstraints(max_length=MAX_TEXT)]
Finite = Annotated[float, Field(allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
FleetSeconds = Annotated[float, Field(ge=0.0, le=1e9, allow_inf_nan=False)]


class StrictModel(BaseModel):
    """Strict base: unknown fields rejected, numbers finite, immutable once built."""

    model_config = ConfigDict(
        extra="forbid",
        frozen=True,
        allow_inf_nan=False,
        str_max_length=MAX_TEXT * 64,
        validate_default=True,
    )


class Message(StrictModel):
    """A bus message: versioned and stamped in fleet seconds."""

    max_payload_bytes: ClassVar[int] = MAX_PAYLOAD_BYTES

    schema_version: Literal[1] = SCHEMA_VERSION
    stamp: FleetSeconds = 0.0

    def to_bytes(self) -> bytes:
        """Encode as the wire (and log) format: compact JSON."""
        return self.model_dump_json().encode()

    @classmethod
    def from_bytes(cls, payload: bytes | bytearray | memoryview) -> Self:
        """Decode a wire payload, enforcing the size limit before parsing."""
        data = bytes(payload)
        if len(data) > cls.max_payload_bytes:
            raise PayloadTooLarge(len(data), cls.max_payload_bytes, cls.__name__)
        try:
            return cls.model_validate_json(data)
        except ValidationError as exc:
            raise DecodeError(cls.__name__, format_errors(exc)) from None
        except (RecursionError, MemoryError, ValueError, UnicodeError) as exc:
            # Bus input is untrusted: whatever the parser throws is this package's own error.
            raise DecodeError(cls.__name__, [f"<document>: cannot be parsed ({type(exc).__name__})"]
                              ) from None


def format_errors(exc: ValidationError) -> list[str]:
    """One line per problem: `field.path: what is wrong (got value)`."""
    lines = []
    for err in exc.errors(include_url=False):
        path = ".".join(str(p) for p in err["loc"]) or "<document>"
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] not in ("missing", "json_invalid") and "input" in err:
            shown = _short(err["input"])
            msg = f"{msg} (got {shown})"
        lines.append(f"{path}: {msg}")
    return lines


def _short(value: object, limit: int = 60) -> str:
    try:
        text = json.dumps(value)
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
