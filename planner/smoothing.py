"""Any-angle shortcuts of roadmap legs (issue 20, stage 1: `[roadmap] smoothing = "shortcut"`).

A lattice leg turns in place at every corner of the 0.5 m, 8-connected lattice. The
shortcut keeps the leg's first and last points and, greedily from the first, jumps
to the farthest later vertex whose straight segment is clear (the greedy line of
sight the RRT*+shortcut baseline uses on its tree path), so the robot drives fewer, longer
runs and turns fewer, smaller angles. The result is still a polyline the robot
drives as it drives any other: turn in place at a vertex, straight rest-to-rest
run (planner.motion), so agents and reservations take it unchanged.

Soundness, and why no python-fcl in the loop. A segment is accepted only when
every sample along it (at most `SAMPLE_CELLS` of a cell apart) lies in a cell of
the inflated grid whose centre is at least R = r + half a cell diagonal + half
the sample spacing from every occupied cell and from outside the map, r being the
roadmap's disc (`Roadmap.radius`: the footprint's bounding radius plus the
clearance, the disc the roadmap keeps free at nodes and along edges). Any point
of the segment is within half a spacing of a sample, and the sample within half
a diagonal of its cell's centre, so the disc of radius r about every point of the
segment is free: the capsule it sweeps is free, like a roadmap edge's. The
footprint, at any heading (turning in place at a vertex, or driving), lies in that
disc. The check can only refuse a clear segment (within R - r, about 8 cm at
0.1 m cells, of an obstacle), never accept a blocked one, and then the lattice
edges stay, which the roadmap proved free exactly. python-fcl per candidate
segment would cost tens of microseconds in Python and cannot run inside the
compiled leg-table kernels; the tests sweep the footprint with fcl against the
map to check this argument independently.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from planner.grid import OccupancyGrid

SAMPLE_CELLS = 0.25  # sample spacing along a segment, in cells


@dataclass(frozen=True, eq=False)
class ShortcutGrid:
    """The map inflated for discs of `radius`: a segment whose samples all fall in free
    cells is clear by `radius` (module docstring). `blocked` is uint8 for the kernels."""

    blocked: np.ndarray  # (rows, cols) uint8, row 0 at the bottom as OccupancyGrid
    x0: float
    y0: float
    resolution: float
    step: float  # m between samples
    radius: float  # m, the disc proven clear


def shortcut_grid(grid: OccupancyGrid, radius: float) -> ShortcutGrid:
    """Inflate `grid` for a disc of `radius` (outside the map counts as occupied)."""
    res = grid.resolution
    step = SAMPLE_CELLS * res
    reach = (radius + res * math.sqrt(2.0) / 2.0 + step / 2.0) / res  # R, in cells
    k = int(math.ceil(reach + 0.5)) + 1
    occ = np.pad(np.asarray(grid.occupied, dtype=bool), k, constant_values=True)
    out = occ.copy()
    rows, cols = occ.shape
    for dr in range(-k, k + 1):
        for dc in range(-k, k + 1):
            # From a cell's centre to the square of the cell offset by (dr, dc); a cell is
            # blocked when that is within R (ties blocked: the disc may not even touch).
            gap = math.hypot(max(abs(dr) - 0.5, 0.0), max(abs(dc) - 0.5, 0.0))
            if (dr == 0 and dc == 0) or gap > reach:
                continue
            src = occ[max(0, -dr): rows - max(0, dr), max(0, -dc): cols - max(0, dc)]
            out[max(0, dr): rows - max(0, -dr), max(0, dc): cols - max(0, -dc)] |= src
    blocked = np.ascontiguousarray(out[k:-k, k:-k], dtype=np.uint8)
    return ShortcutGrid(blocked, grid.origin[0], grid.origin[1], res, step, float(radius))


NO_GRID = np.ones((1, 1), dtype=np.uint8)
"""A grid every segment is blocked on: what the kernels get when nothing is smoothed."""


@nb.njit(cache=True)
def segment_clear(blocked: np.ndarray, x0: float, y0: float, res: float, step: float,
                  ax: float, ay: float, bx: float, by: float) -> bool:  # pragma: no cover
    """Every sample of a-b (both ends included, at most `step` apart) is in a free cell."""
    rows, cols = blocked.shape
    n = int(math.ceil(math.hypot(bx - ax, by - ay) / step)) + 1
    for k in range(n + 1):
        t = k / n
        r = int(math.floor((ay + t * (by - ay) - y0) / res))
        c = int(math.floor((ax + t * (bx - ax) - x0) / res))
        if r < 0 or c < 0 or r >= rows or c >= cols or blocked[r, c]:
            return False
    return True


@nb.njit(cache=True)
def shortcut_polyline(pts: np.ndarray, blocked: np.ndarray, x0: float, y0: float, res: float,
                      step: float) -> np.ndarray:  # pragma: no cover
    """Greedy farthest-visible shortcut of `pts` (k, 2): first and last points kept, each
    kept point joined to the farthest later vertex `segment_clear` accepts (the next
    vertex when none: the lattice's own edge). Never longer than `pts` (triangle
    inequality; `pts` itself when round-off says otherwise)."""
    n = pts.shape[0]
    if n < 3:
        return pts.copy()
    keep = np.empty(n, dtype=np.int64)
    keep[0] = 0
    m = 1
    i = 0
    while i < n - 1:
        j = n - 1
        while j > i + 1 and not segment_clear(blocked, x0, y0, res, step, pts[i, 0],
                                              pts[i, 1], pts[j, 0], pts[j, 1]):
            j -= 1
        keep[m] = j
        m += 1
        i = j
    if m == n:
        return pts.copy()
    out = np.empty((m, 2))
    for q in range(m):
        out[q, 0], out[q, 1] = pts[keep[q], 0], pts[keep[q], 1]
    before, after = 0.0, 0.0
    for q in range(n - 1):
        before += math.hypot(pts[q + 1, 0] - pts[q, 0], pts[q + 1, 1] - pts[q, 1])
    for q in range(m - 1):
        after += math.hypot(out[q + 1, 0] - out[q, 0], out[q + 1, 1] - out[q, 1])
    return pts.copy() if after > before else out


def shortcut(sg: ShortcutGrid, xy: np.ndarray) -> np.ndarray:
    """`shortcut_polyline` of `xy` on `sg` (a new array)."""
    pts = np.ascontiguousarray(xy, dtype=np.float64).reshape(-1, 2)
    return shortcut_polyline(pts, sg.blocked, sg.x0, sg.y0, sg.resolution, sg.step)


__all__ = ["NO_GRID", "SAMPLE_CELLS", "ShortcutGrid", "segment_clear", "shortcut",
           "shortcut_grid", "shortcut_polyline"]
