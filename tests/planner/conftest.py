"""Session fixtures for planner tests: the paper's map and its roadmap, and grid geometry
computed independently of planner/ (brute-force numpy over cells)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from planner.grid import OccupancyGrid
from planner.mapgen import generate_warehouse
from planner.roadmap import Roadmap, build_roadmap
from schemas.config import Footprint
from schemas.mapspec import WarehouseMapSpec

REPO_ROOT = Path(__file__).resolve().parents[2]
MAPF_MAPS = REPO_ROOT / ".." / "shared" / "benchmarks" / "mapf" / "maps"


@pytest.fixture(scope="session")
def paper_grid() -> OccupancyGrid:
    """The paper's 20 m x 20 m warehouse at 0.1 m (default WarehouseMapSpec)."""
    return generate_warehouse(WarehouseMapSpec())


@pytest.fixture(scope="session")
def paper_roadmap(paper_grid: OccupancyGrid) -> Roadmap:
    """The default roadmap (0.5 m lattice, 8-connected) for the default 0.6 x 0.4 m robot."""
    return build_roadmap(paper_grid, Footprint())


def cell_clearance(grid: OccupancyGrid, pts: np.ndarray, window_m: float) -> np.ndarray:
    """Exact distance from each point (M, 2) to the nearest occupied cell or the map's edge,
    looking only at cells within `window_m` (larger distances come back as window_m)."""
    pts = np.asarray(pts, dtype=float).reshape(-1, 2)
    res = grid.resolution
    ox, oy = grid.origin
    k = int(np.ceil(window_m / res)) + 1
    padded = np.pad(grid.occupied, k, constant_values=False)
    col = np.floor((pts[:, 0] - ox) / res).astype(int)
    row = np.floor((pts[:, 1] - oy) / res).astype(int)
    off = np.arange(-k, k + 1)
    dr, dc = np.meshgrid(off, off, indexing="ij")
    rr = row[:, None, None] + dr  # (M, K, K) cell indices around each point
    cc = col[:, None, None] + dc
    inside = (rr >= -k) & (rr < grid.rows + k) & (cc >= -k) & (cc < grid.cols + k)
    occ = np.zeros(rr.shape, dtype=bool)
    occ[inside] = padded[rr[inside] + k, cc[inside] + k]
    x0 = ox + cc * res
    y0 = oy + rr * res
    px, py = pts[:, 0, None, None], pts[:, 1, None, None]
    dx = np.maximum(np.maximum(x0 - px, px - (x0 + res)), 0.0)
    dy = np.maximum(np.maximum(y0 - py, py - (y0 + res)), 0.0)
    d = np.where(occ, np.hypot(dx, dy), np.inf).reshape(len(pts), -1).min(axis=1)
    edge = np.minimum.reduce(
        [pts[:, 0] - ox, ox + grid.width_m - pts[:, 0], pts[:, 1] - oy,
         oy + grid.height_m - pts[:, 1]]
    )
    return np.minimum(np.minimum(d, np.maximum(edge, 0.0)), window_m)


def brute_clearance(grid: OccupancyGrid, pts: np.ndarray) -> np.ndarray:
    """Exact distance from each point to the nearest occupied cell or map edge, over ALL cells."""
    pts = np.asarray(pts, dtype=float).reshape(-1, 2)
    rr, cc = np.nonzero(grid.occupied)
    res = grid.resolution
    x0 = grid.origin[0] + cc * res
    y0 = grid.origin[1] + rr * res
    out = np.empty(len(pts))
    for s in range(0, len(pts), 256):
        p = pts[s : s + 256]
        dx = np.maximum(np.maximum(x0[None] - p[:, :1], p[:, :1] - (x0[None] + res)), 0.0)
        dy = np.maximum(np.maximum(y0[None] - p[:, 1:], p[:, 1:] - (y0[None] + res)), 0.0)
        out[s : s + 256] = np.hypot(dx, dy).min(axis=1) if rr.size else np.inf
    ox, oy = grid.origin
    edge = np.minimum.reduce(
        [pts[:, 0] - ox, ox + grid.width_m - pts[:, 0], pts[:, 1] - oy,
         oy + grid.height_m - pts[:, 1]]
    )
    return np.minimum(out, edge)


def segment_clearance(grid: OccupancyGrid, a: np.ndarray, b: np.ndarray, r: float) -> np.ndarray:
    """Distance from each segment a[i]-b[i] to the nearest corner of an occupied cell (the map's
    border counts as occupied), looking at corners within r of the segment's bounding box.

    Between a segment and a box that do not meet, the closest pair involves a segment end or
    a box corner, and a segment crossing a cell passes within res/sqrt(2) of a corner; so with
    the ends' clearance checked separately and r > res/sqrt(2), d >= r means the disc of radius
    r swept along the segment is free. Results above r are capped at r.
    """
    a = np.asarray(a, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float).reshape(-1, 2)
    res = grid.resolution
    ox, oy = grid.origin
    # vertex (i, j) at (ox + j*res, oy + i*res) is an occupied corner if any cell around it is
    padded = np.pad(grid.occupied, 1, constant_values=True)
    corner = padded[:-1, :-1] | padded[:-1, 1:] | padded[1:, :-1] | padded[1:, 1:]
    lo = np.minimum(a, b) - r
    span = float(np.max(np.maximum(a, b) - np.minimum(a, b))) + 2 * r
    k = int(np.ceil(span / res)) + 2
    j0 = np.floor((lo[:, 0] - ox) / res).astype(int)
    i0 = np.floor((lo[:, 1] - oy) / res).astype(int)
    off = np.arange(k)
    ii = i0[:, None, None] + off[None, :, None]
    jj = j0[:, None, None] + off[None, None, :]
    ii, jj = np.broadcast_arrays(ii, jj)
    inside = (ii >= 0) & (ii <= grid.rows) & (jj >= 0) & (jj <= grid.cols)
    occ = np.zeros(ii.shape, dtype=bool)
    occ[inside] = corner[ii[inside], jj[inside]]
    px, py = ox + jj * res, oy + ii * res
    ax, ay = a[:, 0, None, None], a[:, 1, None, None]
    dx, dy = (b[:, 0] - a[:, 0])[:, None, None], (b[:, 1] - a[:, 1])[:, None, None]
    t = np.clip(((px - ax) * dx + (py - ay) * dy) / np.maximum(dx * dx + dy * dy, 1e-18), 0, 1)
    d = np.hypot(px - (ax + t * dx), py - (ay + t * dy))
    return np.minimum(np.where(occ, d, np.inf).reshape(len(a), -1).min(axis=1), r)
