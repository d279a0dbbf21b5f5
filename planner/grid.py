"""The occupancy grid every map source produces (y up, row 0 at the bottom)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from planner.errors import MapError


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """A boolean occupancy grid in world metres.

    Row `r` covers y in [origin_y + r*res, origin_y + (r+1)*res) and column `c`
    covers x in [origin_x + c*res, origin_x + (c+1)*res): row 0 is the bottom of
    the map, as in ROS `nav_msgs/OccupancyGrid`. The array is copied and made
    read-only on construction, so a grid can be shared without being changed.
    """

    occupied: np.ndarray
    resolution: float
    origin: tuple[float, float] = (0.0, 0.0)
    stations: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    name: str = "map"

    def __post_init__(self) -> None:
        occ = np.array(self.occupied, dtype=bool, copy=True)
        if occ.ndim != 2 or occ.shape[0] == 0 or occ.shape[1] == 0:
            raise MapError(f"occupied must be a non-empty 2-D array (got shape {occ.shape})")
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise MapError(f"resolution must be positive metres (got {self.resolution})")
        ox, oy = (float(v) for v in self.origin)
        if not (math.isfinite(ox) and math.isfinite(oy)):
            raise MapError(f"origin must be finite (got {self.origin})")
        occ.flags.writeable = False
        stations = {str(k): (float(v[0]), float(v[1])) for k, v in self.stations.items()}
        object.__setattr__(self, "occupied", occ)
        object.__setattr__(self, "resolution", float(self.resolution))
        object.__setattr__(self, "origin", (ox, oy))
        object.__setattr__(self, "stations", MappingProxyType(stations))

    @property
    def rows(self) -> int:
        return int(self.occupied.shape[0])

    @property
    def cols(self) -> int:
        return int(self.occupied.shape[1])

    @property
    def width_m(self) -> float:
        return self.cols * self.resolution

    @property
    def height_m(self) -> float:
        return self.rows * self.resolution

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """(row, col) of the cell holding world point (x, y); may lie outside the grid."""
        c = math.floor((x - self.origin[0]) / self.resolution)
        r = math.floor((y - self.origin[1]) / self.resolution)
        return r, c

    def center_of(self, r: int, c: int) -> tuple[float, float]:
        """World coordinates of the centre of cell (r, c)."""
        return (
            self.origin[0] + (c + 0.5) * self.resolution,
            self.origin[1] + (r + 0.5) * self.resolution,
        )

    def in_bounds(self, r: int, c: int) -> bool:
        return 0 <= r < self.rows and 0 <= c < self.cols

    def is_free_point(self, x: float, y: float) -> bool:
        """True when (x, y) lies inside the map in a free cell."""
        r, c = self.cell_of(x, y)
        return self.in_bounds(r, c) and not bool(self.occupied[r, c])

    def with_stations(self, stations: Mapping[str, tuple[float, float]]) -> OccupancyGrid:
        """A copy with `stations` added (a name given again replaces the old position)."""
        merged = dict(self.stations)
        merged.update(stations)
        return OccupancyGrid(self.occupied, self.resolution, self.origin, merged, self.name)

    def __reduce__(self) -> tuple[type[OccupancyGrid], tuple[object, ...]]:
        # the read-only stations view does not pickle; rebuild from plain values
        return (
            OccupancyGrid,
            (np.array(self.occupied), self.resolution, self.origin, dict(self.stations), self.name),
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, OccupancyGrid):
            return NotImplemented
        return (
            self.resolution == other.resolution
            and self.origin == other.origin
            and self.name == other.name
            and dict(self.stations) == dict(other.stations)
            and self.occupied.shape == other.occupied.shape
            and bool(np.array_equal(self.occupied, other.occupied))
        )


__all__ = ["OccupancyGrid"]
