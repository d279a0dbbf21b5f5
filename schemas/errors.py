"""Exception tree of the schemas package."""

from __future__ import annotations


class SchemaError(Exception):
    """Base of every error raised while decoding or validating a document."""


class PayloadTooLarge(SchemaError):
    """A payload exceeds the size its message type allows."""

    def __init__(self, size: int, limit: int, what: str) -> None:
        super().__init__(f"{what}: payload of {size} bytes exceeds the limit of {limit} bytes")
        self.size = size
        self.limit = limit


class DecodeError(SchemaError):
    """A payload is not valid for its model; `problems` holds one line per field problem."""

    def __init__(self, what: str, problems: list[str]) -> None:
        super().__init__(f"{what}: " + "; ".join(problems))
        self.what = what
        self.problems = problems
