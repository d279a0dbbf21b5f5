"""Validate order, config and map files: one line per problem, naming the field path."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ValidationError

from schemas.common import format_errors
from schemas.config import FleetConfig
from schemas.mapspec import MapFile
from schemas.orders import Order, OrderFile

Kind = Literal["order", "config", "map"]


def load_document(path: Path) -> object:
    """Parse JSON or TOML by extension (TOML for .toml, JSON otherwise)."""
    text = path.read_text()
    if path.suffix == ".toml":
        return tomllib.loads(text)
    return json.loads(text)


def validate_data(kind: Kind, data: object) -> list[str]:
    """Problems of `data` as a document of `kind`; empty when valid."""
    model: type[BaseModel]
    if kind == "order":
        is_batch = isinstance(data, dict) and "orders" in data
        model = OrderFile if is_batch else Order
    elif kind == "config":
        model = FleetConfig
    else:
        model = MapFile
    try:
        model.model_validate(data)
    except ValidationError as exc:
        return format_errors(exc)
    return []


def validate_file(kind: Kind, path: str | Path) -> list[str]:
    """Problems of the file at `path`; unreadable or unparsable files are one problem."""
    p = Path(path)
    try:
        data = load_document(p)
    except FileNotFoundError:
        return [f"<file>: {p} does not exist"]
    except (json.JSONDecodeError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        return [f"<document>: not valid {'TOML' if p.suffix == '.toml' else 'JSON'}: {exc}"]
    return validate_data(kind, data)


__all__ = ["Kind", "validate_data", "validate_file"]
