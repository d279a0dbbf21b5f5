"""Obstacle geometry for python-fcl: occupied cells merged into few axis-aligned boxes.

A 20 m x 20 m map at 0.1 m has 40 000 cells but a few dozen boxes once runs of
occupied cells in a row are merged with identical runs in the rows above, so one
broad-phase query costs microseconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import fcl
import numpy as np

from planner.grid import OccupancyGrid

# Obstacles are tall prisms centred on z = 0: any footprint or swept shape centred
# on z = 0 (and shorter than this) meets a box exactly when their 2-D outlines meet.
OBSTACLE_HEIGHT = 1000.0


def merge_cells(occupied: np.ndarray) -> np.ndarray:
    """Cover the True cells with disjoint rectangles, as rows (r0, c0, r1, c1), ends exclusive.

    Greedy: each row's maximal runs, extended upwards while the next row has the
    very same run. Exact cover, not a minimum one; shelves and walls become one box each.
    """
    occ = np.asarray(occupied, dtype=bool)
    rows, cols = occ.shape
    boxes: list[tuple[int, int, int, int]] = []
    open_runs: dict[tuple[int, int], int] = {}
    for r in range(rows + 1):
        runs: set[tuple[int, int]] = set()
        if r < rows:
            d = np.diff(np.concatenate(([0], occ[r].view(np.int8), [0])))
            starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
            runs = set(zip(starts.tolist(), ends.tolist(), strict=True))
        for run in [k for k in open_runs if k not in runs]:
            boxes.append((open_runs.pop(run), run[0], r, run[1]))
        for run in runs:
            open_runs.setdefault(run, r)
    if not boxes:
        return np.zeros((0, 4), dtype=np.int64)
    return np.array(sorted(boxes), dtype=np.int64)


def world_boxes(grid: OccupancyGrid, cell_boxes: np.ndarray) -> np.ndarray:
    """Cell rectangles (r0, c0, r1, c1) as world rectangles (x0, y0, x1, y1)."""
    b = np.asarray(cell_boxes, dtype=float).reshape(-1, 4)
    ox, oy = grid.origin
    res = grid.resolution
    return np.stack(
        [ox + b[:, 1] * res, oy + b[:, 0] * res, ox + b[:, 3] * res, oy + b[:, 2] * res], axis=1
    )


def _box_object(x0: float, y0: float, x1: float, y1: float) -> fcl.CollisionObject:
    shape = fcl.Box(x1 - x0, y1 - y0, OBSTACLE_HEIGHT)
    return fcl.CollisionObject(
        shape, fcl.Transform(np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.0]))
    )


@dataclass
class ObstacleMap:
    """A map's obstacles as fcl boxes in a dynamic AABB tree.

    With `bounded`, four boxes frame the map so leaving it counts as a collision.
    """

    grid: OccupancyGrid
    boxes: np.ndarray  # (K, 4) world x0, y0, x1, y1
    manager: fcl.DynamicAABBTreeCollisionManager
    objects: list[fcl.CollisionObject] = field(repr=False)

    def collides(self, obj: fcl.CollisionObject) -> bool:
        """True when `obj` touches any obstacle."""
        if not self.objects:
            return False
        data = fcl.CollisionData()
        self.manager.collide(obj, data, fcl.defaultCollisionCallback)
        return bool(data.result.is_collision)

    def distance(self, obj: fcl.CollisionObject) -> float:
        """Separation between `obj` and the nearest obstacle (<= 0 when touching; inf if none)."""
        if not self.objects:
            return float("inf")
        data = fcl.DistanceData()
        self.manager.distance(obj, data, fcl.defaultDistanceCallback)
        return float(data.result.min_distance)


def build_obstacles(grid: OccupancyGrid, bounded: bool = True) -> ObstacleMap:
    """Merge the grid's occupied cells into boxes and load them into a broad-phase manager."""
    boxes = world_boxes(grid, merge_cells(grid.occupied))
    if bounded:
        ox, oy = grid.origin
        w, h = grid.width_m, grid.height_m
        t = max(w, h, 1.0)
        frame = np.array(
            [
                [ox - t, oy - t, ox + w + t, oy],  # below
                [ox - t, oy + h, ox + w + t, oy + h + t],  # above
                [ox - t, oy, ox, oy + h],  # left
                [ox + w, oy, ox + w + t, oy + h],  # right
            ]
        )
        boxes = np.concatenate([boxes, frame]) if boxes.size else frame
    objects = [_box_object(*map(float, b)) for b in boxes]
    manager = fcl.DynamicAABBTreeCollisionManager()
    if objects:
        manager.registerObjects(objects)
        manager.setup()
    return ObstacleMap(grid, boxes, manager, objects)


def sweep_object(
    xa: float, ya: float, xb: float, yb: float, radius: float
) -> fcl.CollisionObject:
    """The rectangle a disc of `radius` sweeps between the centres a and b (end discs excluded).

    Together with the discs at both ends (checked as nodes) this is the exact swept
    area (a capsule) of a robot that turns in place and drives straight from a to b.
    """
    dx, dy = xb - xa, yb - ya
    length = float(np.hypot(dx, dy))
    theta = float(np.arctan2(dy, dx))
    c, s = np.cos(theta / 2), np.sin(theta / 2)
    shape = fcl.Box(max(length, 1e-9), 2 * radius, 1.0)
    tf = fcl.Transform(np.array([c, 0.0, 0.0, s]), np.array([(xa + xb) / 2, (ya + yb) / 2, 0.0]))
    return fcl.CollisionObject(shape, tf)


def disc_object(x: float, y: float, radius: float) -> fcl.CollisionObject:
    """A disc (thin cylinder) of `radius` at (x, y): a robot turning in place there."""
    return fcl.CollisionObject(fcl.Cylinder(radius, 1.0), fcl.Transform(np.array([x, y, 0.0])))


__all__ = [
    "OBSTACLE_HEIGHT", "ObstacleMap", "build_obstacles", "disc_object", "merge_cells",
    "sweep_object", "world_boxes",
]
