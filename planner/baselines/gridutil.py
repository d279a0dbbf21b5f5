"""The occupancy-grid view the baselines share: frame conversion, inflation, segment checks.

Works on any grid object with `occupied` (bool, rows x cols, row 0 at the bottom,
y up), `resolution` (m per cell) and `origin` (x, y of the lower-left corner of
cell (0, 0)), i.e. `planner.grid.OccupancyGrid`. The baselines never modify it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from planner.baselines.result import StartBlockedError

# The exact segment check costs samples x nearby occupied cells; it is meant for the
# short stubs at stations, so longer segments are left to the inflated grid alone.
EXACT_MAX_M = 2.0


class GridLike(Protocol):
    occupied: np.ndarray
    resolution: float


def _origin_xy(grid: Any) -> tuple[float, float]:
    o = getattr(grid, "origin", (0.0, 0.0))
    if hasattr(o, "x") and hasattr(o, "y"):
        return float(o.x), float(o.y)
    return float(o[0]), float(o[1])


@dataclass(frozen=True)
class GridFrame:
    """A grid's geometry plus an inflated copy for a robot of bounding radius `radius`.

    `blocked[r, c]` is True when a disk of radius `radius + margin` at the centre of
    cell (r, c) touches an occupied cell, with `margin` = half a cell diagonal plus a
    quarter cell. Any point of a free cell is then clear by `radius` plus a quarter
    cell, so a straight move between free neighbouring centres, or a segment whose
    samples half a cell apart all lie in free cells, is clear by `radius`.
    """

    occupied: np.ndarray
    blocked: np.ndarray
    resolution: float
    x0: float
    y0: float
    radius: float

    @property
    def shape(self) -> tuple[int, int]:
        return self.occupied.shape  # type: ignore[return-value]

    def cell(self, x: float, y: float) -> tuple[int, int]:
        """(row, col) of the cell containing (x, y); may be outside the grid."""
        return (int(math.floor((y - self.y0) / self.resolution)),
                int(math.floor((x - self.x0) / self.resolution)))

    def center(self, r: int, c: int) -> tuple[float, float]:
        return (self.x0 + (c + 0.5) * self.resolution, self.y0 + (r + 0.5) * self.resolution)

    def inside(self, r: int, c: int) -> bool:
        rows, cols = self.occupied.shape
        return 0 <= r < rows and 0 <= c < cols

    def free_cell(self, r: int, c: int) -> bool:
        return self.inside(r, c) and not bool(self.blocked[r, c])

    def free_xy(self, x: float, y: float) -> bool:
        r, c = self.cell(x, y)
        return self.free_cell(r, c)

    def segment_free(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Every sample (spacing <= half a cell) of segment a-b is in a free inflated cell.

        Every point of the segment is within a quarter cell of a sample, and every
        sample is clear by `radius` plus a quarter cell (see the class docstring).
        """
        d = float(math.hypot(b[0] - a[0], b[1] - a[1]))
        n = max(2, int(math.ceil(d / (0.5 * self.resolution))) + 1)
        t = np.linspace(0.0, 1.0, n)
        xs = a[0] + t * (b[0] - a[0])
        ys = a[1] + t * (b[1] - a[1])
        rr = np.floor((ys - self.y0) / self.resolution).astype(int)
        cc = np.floor((xs - self.x0) / self.resolution).astype(int)
        rows, cols = self.occupied.shape
        if rr.min() < 0 or cc.min() < 0 or rr.max() >= rows or cc.max() >= cols:
            return False
        return not bool(self.blocked[rr, cc].any())

    def clearance(self, pts: np.ndarray) -> float:
        """Exact smallest distance from the points (k, 2) to an occupied cell (or the map edge)."""
        pts = np.asarray(pts, dtype=float).reshape(-1, 2)
        rows, cols = self.occupied.shape
        res = self.resolution
        edge = float(min((pts[:, 0] - self.x0).min(), (self.x0 + cols * res - pts[:, 0]).min(),
                         (pts[:, 1] - self.y0).min(), (self.y0 + rows * res - pts[:, 1]).min()))
        reach = self.radius + res
        r0, c0 = self.cell(float(pts[:, 0].min()) - reach, float(pts[:, 1].min()) - reach)
        r1, c1 = self.cell(float(pts[:, 0].max()) + reach, float(pts[:, 1].max()) + reach)
        r0, c0, r1, c1 = max(r0, 0), max(c0, 0), min(r1, rows - 1), min(c1, cols - 1)
        rr, cc = np.nonzero(self.occupied[r0: r1 + 1, c0: c1 + 1])
        if rr.size == 0:
            return edge
        lx = self.x0 + (cc + c0) * res
        ly = self.y0 + (rr + r0) * res
        px, py = pts[:, 0:1], pts[:, 1:2]
        dx = np.maximum(np.maximum(lx - px, px - (lx + res)), 0.0)
        dy = np.maximum(np.maximum(ly - py, py - (ly + res)), 0.0)
        return min(edge, float(np.hypot(dx, dy).min()))

    def segment_clear(self, a: np.ndarray, b: np.ndarray) -> bool:
        """segment_free, or else (for segments up to EXACT_MAX_M) an exact check: samples a
        hundredth of a metre apart keep `radius` plus that spacing from every occupied cell."""
        if self.segment_free(a, b):
            return True
        d = float(math.hypot(b[0] - a[0], b[1] - a[1]))
        if d > EXACT_MAX_M:
            return False
        step = 0.01
        n = max(2, int(math.ceil(d / step)) + 1)
        t = np.linspace(0.0, 1.0, n)[:, None]
        pts = np.asarray(a, dtype=float) + t * (np.asarray(b, dtype=float) - np.asarray(a))
        return self.clearance(pts) >= self.radius + step / 2

    def attach(self, x: float, y: float, what: str) -> tuple[int, int]:
        """The free cell a path from/to (x, y) starts/ends in.

        Its own cell when that is free; else the nearest free cell (within half a metre)
        whose centre is reached from (x, y) by an exactly clear straight segment: a
        station may lie closer to a shelf than the conservative inflation allows while
        the robot there is still clear. StartBlockedError when there is none.
        """
        r, c = self.cell(x, y)
        if self.free_cell(r, c):
            return r, c
        p = np.array([x, y])
        if self.clearance(p) >= self.radius:
            k = int(math.ceil(0.5 / self.resolution))
            cand = [(math.hypot(dr, dc), r + dr, c + dc)
                    for dr in range(-k, k + 1) for dc in range(-k, k + 1)]
            for _, rr, cc in sorted(cand):
                if self.free_cell(rr, cc) and self.segment_clear(p, np.array(self.center(rr, cc))):
                    return rr, cc
        raise StartBlockedError(
            f"{what} ({x:.2f}, {y:.2f}) is within {self.radius:.2f} m of an obstacle "
            f"or outside the map"
        )


def dilate(occupied: np.ndarray, radius_cells: float) -> np.ndarray:
    """Cells whose centre is within `radius_cells` (in cells) of some occupied cell's square."""
    occ = np.asarray(occupied, dtype=bool)
    k = int(math.ceil(radius_cells + 0.5))
    out = occ.copy()
    rows, cols = occ.shape
    for dr in range(-k, k + 1):
        for dc in range(-k, k + 1):
            # Distance from a cell centre to the square of the cell offset by (dr, dc).
            gap = math.hypot(max(abs(dr) - 0.5, 0.0), max(abs(dc) - 0.5, 0.0))
            if (dr == 0 and dc == 0) or gap >= radius_cells:
                continue
            src = occ[max(0, -dr): rows - max(0, dr), max(0, -dc): cols - max(0, dc)]
            out[max(0, dr): rows - max(0, -dr), max(0, dc): cols - max(0, -dc)] |= src
    return out


def grid_frame(grid: Any, radius: float) -> GridFrame:
    """The frame of `grid` inflated for a robot whose bounding radius is `radius` metres."""
    occ = np.asarray(grid.occupied, dtype=bool)
    res = float(grid.resolution)
    x0, y0 = _origin_xy(grid)
    margin = res * (math.sqrt(2.0) / 2.0 + 0.25)
    blocked = dilate(occ, (radius + margin) / res)
    return GridFrame(occ, blocked, res, x0, y0, radius)


__all__ = ["GridFrame", "GridLike", "dilate", "grid_frame"]
