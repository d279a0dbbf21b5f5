"""The `map` bus message (schemas.fleet.MapMessage) to and from grids and roadmaps.

Station x, y in the message are the station as the map defines it; `node` is the
roadmap node it snaps to (where robots stand, `Roadmap.station_xy`).
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
from pydantic import ValidationError

from planner.errors import MapError, RoadmapError
from planner.grid import OccupancyGrid
from planner.roadmap import Roadmap
from schemas.config import Footprint
from schemas.fleet import MapMessage, Station


def encode_rle(occupied: np.ndarray) -> list[int]:
    """Run lengths of the row-major grid, alternating free/occupied, starting with free."""
    flat = np.asarray(occupied, dtype=bool).ravel()
    if flat.size == 0:
        return []
    change = np.flatnonzero(flat[1:] != flat[:-1]) + 1
    bounds = np.concatenate(([0], change, [flat.size]))
    runs = np.diff(bounds).tolist()
    return [0, *runs] if flat[0] else runs


def decode_rle(runs: list[int], rows: int, cols: int) -> np.ndarray:
    """Inverse of encode_rle; MapError when the runs do not fill rows x cols exactly."""
    arr = np.asarray(runs, dtype=np.int64)
    if arr.size and arr.min() < 0:
        raise MapError("occupancy_rle: negative run length")
    if int(arr.sum()) != rows * cols:
        raise MapError(
            f"occupancy_rle: runs cover {int(arr.sum())} cells, the grid has {rows} x {cols}"
        )
    values = np.arange(arr.size) % 2 == 1  # even runs free, odd runs occupied
    return np.repeat(values, arr).reshape(rows, cols)


def to_map_message(grid: OccupancyGrid, roadmap: Roadmap, stamp: float = 0.0) -> MapMessage:
    """The map message the dispatcher publishes for `grid` and its `roadmap`."""
    stations = [
        Station(name=name, x=grid.stations[name][0], y=grid.stations[name][1], node=node)
        if name in grid.stations
        else Station(name=name, x=roadmap.station_xy(name)[0], y=roadmap.station_xy(name)[1],
                     node=node)
        for name, node in sorted(roadmap.stations.items())
    ]
    edges = sorted((min(int(u), int(v)), max(int(u), int(v))) for u, v in roadmap.graph.edges)
    try:
        return MapMessage(
            stamp=stamp,
            name=grid.name,
            resolution=grid.resolution,
            width=grid.cols,
            height=grid.rows,
            origin_x=grid.origin[0],
            origin_y=grid.origin[1],
            occupancy_rle=encode_rle(grid.occupied),
            stations=stations,
            nodes=[(float(x), float(y)) for x, y in roadmap.positions],
            edges=edges,
        )
    except ValidationError as e:
        raise MapError(f"map {grid.name!r} does not fit a map message: {e}") from None


def grid_from_map_message(msg: MapMessage) -> OccupancyGrid:
    """The occupancy grid (with its stations) a map message carries."""
    occ = decode_rle(msg.occupancy_rle, msg.height, msg.width)
    stations = {s.name: (s.x, s.y) for s in msg.stations}
    return OccupancyGrid(occ, msg.resolution, (msg.origin_x, msg.origin_y), stations, msg.name)


def roadmap_from_map_message(
    msg: MapMessage, footprint: Footprint, clearance_m: float = 0.0
) -> Roadmap:
    """The roadmap a map message carries; edge lengths are recomputed from node positions."""
    grid = grid_from_map_message(msg)
    positions = np.array(msg.nodes, dtype=float).reshape(-1, 2)
    n = len(positions)
    graph = nx.Graph()
    graph.add_nodes_from((i, {"pos": (float(x), float(y))}) for i, (x, y) in enumerate(positions))
    for u, v in msg.edges:
        if not (0 <= u < n and 0 <= v < n) or u == v:
            raise RoadmapError(f"edges: ({u}, {v}) is not an edge between nodes 0..{n - 1}")
        length = math.hypot(*(positions[v] - positions[u]))
        graph.add_edge(u, v, length=length)
    stations: dict[str, int] = {}
    for s in msg.stations:
        if not 0 <= s.node < n:
            raise RoadmapError(f"stations: {s.name} snaps to node {s.node}, not in 0..{n - 1}")
        stations[s.name] = s.node
    lengths = [d["length"] for _, _, d in graph.edges(data=True)]
    lattice = float(min(lengths)) if lengths else 1.0  # the axis-aligned step
    radius = footprint.bounding_radius + clearance_m
    return Roadmap(grid, graph, positions, stations, footprint, lattice, radius)


__all__ = [
    "decode_rle", "encode_rle", "grid_from_map_message", "roadmap_from_map_message",
    "to_map_message",
]
