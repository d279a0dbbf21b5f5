"""One entry point from a map spec (schemas.mapspec) to an occupancy grid."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

from pydantic import ValidationError

from planner.errors import MapError
from planner.grid import OccupancyGrid
from planner.mapgen import generate_warehouse
from planner.movingai import read_movingai
from planner.rosmap import read_ros_map
from schemas.common import format_errors
from schemas.mapspec import (
    MapFile,
    MovingAiMapSpec,
    RoadmapSpec,
    RosMapSpec,
    StationSpec,
    WarehouseMapSpec,
)
from schemas.validate import load_document


def _resolve(path: str, base_dir: Path | None) -> Path:
    p = Path(path)
    return p if p.is_absolute() or base_dir is None else base_dir / p


def _with_spec_stations(grid: OccupancyGrid, stations: list[StationSpec]) -> OccupancyGrid:
    clash = sorted(s.name for s in stations if s.name in grid.stations)
    if clash:
        raise MapError(f"stations: {', '.join(clash)} already defined by the map")
    return grid.with_stations({s.name: (s.x, s.y) for s in stations}) if stations else grid


def load_map(
    spec: WarehouseMapSpec | RosMapSpec | MovingAiMapSpec, base_dir: Path | None = None
) -> OccupancyGrid:
    """The grid `spec` describes, with its stations; relative paths are taken from `base_dir`."""
    if isinstance(spec, WarehouseMapSpec):
        return generate_warehouse(spec)  # adds spec.stations itself
    if isinstance(spec, RosMapSpec):
        return _with_spec_stations(read_ros_map(_resolve(spec.yaml, base_dir)), spec.stations)
    if isinstance(spec, MovingAiMapSpec):
        grid = read_movingai(_resolve(spec.path, base_dir), spec.resolution)
        return _with_spec_stations(grid, spec.stations)
    raise MapError(f"unknown map kind {getattr(spec, 'kind', spec)!r}")


def load_map_file(path: str | Path) -> tuple[OccupancyGrid, RoadmapSpec]:
    """Load a map spec file (TOML or JSON, as `antfleet validate map` checks it)."""
    p = Path(path)
    try:
        doc = MapFile.model_validate(load_document(p))
    except OSError as e:
        raise MapError(f"{p}: cannot read ({e.strerror})") from None
    except (json.JSONDecodeError, tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise MapError(f"{p}: not valid TOML/JSON: {e}") from None
    except ValidationError as e:
        raise MapError(f"{p}: " + "; ".join(format_errors(e))) from None
    return load_map(doc.map, p.parent), doc.roadmap


__all__ = ["load_map", "load_map_file"]
