"""The paper's warehouse map (sec. III: 20 m x 20 m, 0.1 m cells, shelves and walls), seeded.

Layout, in cells so every edge is exact at the chosen resolution: outer walls;
`shelf_rows` rows of `shelves_per_row` shelves (length along x, depth along y)
with `aisle_m` between rows and `cross_aisle_m` between shelves of a row, the
block centred in the room (the margins left over are the outer aisles and must be
at least as wide as the inner ones); stations alternate between the lower and the
upper face of each shelf, `STATION_OFFSET_M` out into the aisle; docks sit in a
row along the bottom wall; `extra_obstacles` random boxes keep `EXTRA_GAP_M` from
everything so they never block an aisle, a station or a dock.
"""

from __future__ import annotations

import math

import numpy as np

from planner.errors import MapError
from planner.grid import OccupancyGrid
from schemas.mapspec import WarehouseMapSpec

# A 0.6 m x 0.4 m robot turning in place sweeps a disc of radius 0.36 m; stations
# and docks keep this much free space around them so it can turn there.
ROTATE_RADIUS_M = 0.4
# Distance of a station (or dock) from the shelf face (or wall) it serves.
STATION_OFFSET_M = 0.6
# Side of the random extra boxes.
EXTRA_SIZE_M = (0.3, 0.8)
# Gap kept between an extra box and any other obstacle, station or dock: wider than
# the robot's 0.72 m diameter plus one 0.5 m lattice step, so a lattice row always
# passes between them.
EXTRA_GAP_M = 1.3
_EXTRA_TRIES_PER_BOX = 500


def _cells(metres: float, res: float) -> int:
    return int(round(metres / res))


def clearance(grid: OccupancyGrid, x: float, y: float, max_r: float) -> float:
    """Exact distance from (x, y) to the nearest occupied cell (or map edge), capped at max_r."""
    res = grid.resolution
    ox, oy = grid.origin
    edge = min(x - ox, ox + grid.width_m - x, y - oy, oy + grid.height_m - y)
    if edge <= 0:
        return 0.0
    r0, c0 = grid.cell_of(x - max_r, y - max_r)
    r1, c1 = grid.cell_of(x + max_r, y + max_r)
    r0, c0 = max(r0, 0), max(c0, 0)
    r1, c1 = min(r1, grid.rows - 1), min(c1, grid.cols - 1)
    window = grid.occupied[r0 : r1 + 1, c0 : c1 + 1]
    rr, cc = np.nonzero(window)
    best = min(edge, max_r)
    if rr.size:
        x0 = ox + (cc + c0) * res
        y0 = oy + (rr + r0) * res
        dx = np.maximum(np.maximum(x0 - x, x - (x0 + res)), 0.0)
        dy = np.maximum(np.maximum(y0 - y, y - (y0 + res)), 0.0)
        best = min(best, float(np.min(np.hypot(dx, dy))))
    return best


def _check_fit(name: str, needed: int, available: int, res: float, what: str) -> None:
    if needed > available:
        raise MapError(
            f"{name}: {what} need {needed * res:g} m but only {available * res:g} m are available"
        )


def generate_warehouse(spec: WarehouseMapSpec) -> OccupancyGrid:
    """Generate the warehouse of `spec`; MapError names the parameter when a layout does not fit."""
    res = spec.resolution
    cols, rows = _cells(spec.width_m, res), _cells(spec.height_m, res)
    wall = max(1, _cells(spec.wall_m, res))
    if 2 * wall >= min(rows, cols):
        raise MapError(f"wall_m: walls of {spec.wall_m:g} m leave no room inside the map")
    occ = np.zeros((rows, cols), dtype=bool)
    occ[:wall, :] = occ[-wall:, :] = True
    occ[:, :wall] = occ[:, -wall:] = True
    inner_w, inner_h = cols - 2 * wall, rows - 2 * wall

    stations: dict[str, tuple[float, float]] = {}
    if spec.shelf_rows > 0:
        depth = max(1, _cells(spec.shelf_depth_m, res))
        length = max(1, _cells(spec.shelf_length_m, res))
        aisle = max(1, _cells(spec.aisle_m, res))
        cross = max(1, _cells(spec.cross_aisle_m, res))
        offset = min(STATION_OFFSET_M, spec.aisle_m / 2)
        if offset < ROTATE_RADIUS_M:
            raise MapError(
                f"aisle_m: {spec.aisle_m:g} m aisles leave no room for a robot to turn at a "
                f"station (need at least {2 * ROTATE_RADIUS_M:g} m)"
            )
        n = spec.shelf_rows
        block_h = n * depth + (n - 1) * aisle
        _check_fit(
            "shelf_rows", block_h + 2 * aisle, inner_h, res,
            f"{n} shelf rows of shelf_depth_m={spec.shelf_depth_m:g} with aisle_m="
            f"{spec.aisle_m:g} (and an aisle above and below)",
        )
        m = spec.shelves_per_row
        block_w = m * length + (m - 1) * cross
        _check_fit(
            "shelves_per_row", block_w + 2 * cross, inner_w, res,
            f"{m} shelves of shelf_length_m={spec.shelf_length_m:g} with cross_aisle_m="
            f"{spec.cross_aisle_m:g} (and a cross aisle at each end)",
        )
        bottom = wall + (inner_h - block_h) // 2
        left = wall + (inner_w - block_w) // 2
        k = 0
        for i in range(n):
            r0 = bottom + i * (depth + aisle)
            for j in range(m):
                c0 = left + j * (length + cross)
                occ[r0 : r0 + depth, c0 : c0 + length] = True
                for s in range(spec.stations_per_shelf):
                    k += 1
                    x = (c0 + (s + 0.5) * length / spec.stations_per_shelf) * res
                    if s % 2 == 0:
                        y = r0 * res - offset
                    else:
                        y = (r0 + depth) * res + offset
                    stations[f"s{k:02d}"] = (round(x, 6), round(y, 6))

    for d in range(spec.docks):
        x = (wall + (d + 0.5) * inner_w / spec.docks) * res
        stations[f"dock{d + 1}"] = (round(x, 6), round(wall * res + STATION_OFFSET_M, 6))

    for st in spec.stations:
        if st.name in stations:
            raise MapError(f"stations: name {st.name!r} is already a generated station or dock")
        stations[st.name] = (st.x, st.y)

    bare = OccupancyGrid(occ, res, (0.0, 0.0), {}, "warehouse")
    for name, (x, y) in stations.items():
        if name in {st.name for st in spec.stations}:
            continue  # user stations are checked by the roadmap, which names them
        if clearance(bare, x, y, ROTATE_RADIUS_M) < ROTATE_RADIUS_M:
            param = "docks" if name.startswith("dock") else "stations_per_shelf"
            raise MapError(
                f"{param}: station {name} at ({x:.2f}, {y:.2f}) has less than "
                f"{ROTATE_RADIUS_M:g} m of free space for a robot to turn"
            )

    if spec.extra_obstacles:
        occ = _add_extra_obstacles(occ, res, wall, stations, spec)
    return OccupancyGrid(occ, res, (0.0, 0.0), stations, "warehouse")


def _add_extra_obstacles(
    occ: np.ndarray,
    res: float,
    wall: int,
    stations: dict[str, tuple[float, float]],
    spec: WarehouseMapSpec,
) -> np.ndarray:
    rng = np.random.default_rng(spec.seed)
    occ = occ.copy()
    rows, cols = occ.shape
    gap = math.ceil(EXTRA_GAP_M / res)
    lo, hi = max(1, _cells(EXTRA_SIZE_M[0], res)), max(1, _cells(EXTRA_SIZE_M[1], res))
    pts = np.array(list(stations.values()), dtype=float).reshape(-1, 2)
    placed = 0
    for _ in range(_EXTRA_TRIES_PER_BOX * spec.extra_obstacles):
        if placed == spec.extra_obstacles:
            break
        h, w = (int(v) for v in rng.integers(lo, hi + 1, size=2))
        r0 = int(rng.integers(wall, max(wall + 1, rows - wall - h)))
        c0 = int(rng.integers(wall, max(wall + 1, cols - wall - w)))
        if occ[max(r0 - gap, 0) : r0 + h + gap, max(c0 - gap, 0) : c0 + w + gap].any():
            continue
        if pts.size:
            # distance from each station to the box, which must leave the station its gap
            dx = np.maximum(np.maximum(c0 * res - pts[:, 0], pts[:, 0] - (c0 + w) * res), 0.0)
            dy = np.maximum(np.maximum(r0 * res - pts[:, 1], pts[:, 1] - (r0 + h) * res), 0.0)
            if float(np.min(np.hypot(dx, dy))) < EXTRA_GAP_M:
                continue
        occ[r0 : r0 + h, c0 : c0 + w] = True
        placed += 1
    if placed < spec.extra_obstacles:
        raise MapError(
            f"extra_obstacles: only {placed} of {spec.extra_obstacles} boxes fit with "
            f"{EXTRA_GAP_M:g} m of room around each (seed {spec.seed})"
        )
    return occ


__all__ = ["EXTRA_GAP_M", "ROTATE_RADIUS_M", "STATION_OFFSET_M", "clearance", "generate_warehouse"]
