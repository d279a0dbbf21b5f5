"""Robot footprints as python-fcl collision objects (shared by roadmap, agents, analysis)."""

from __future__ import annotations

import math

import fcl
import numpy as np

from planner.motion import wrap_angle
from schemas.config import Footprint

# Footprints are extruded to a thin prism so 2-D checks run on fcl's 3-D primitives.
PRISM_HEIGHT = 1.0
PoseT = tuple[float, float, float]  # x, y, heading


def footprint_geometry(fp: Footprint, inflate: float = 0.0) -> fcl.CollisionGeometry:
    """The fcl shape of a footprint, grown by `inflate` metres on every side."""
    if fp.shape == "circle":
        return fcl.Cylinder(fp.radius + inflate, PRISM_HEIGHT)
    return fcl.Box(fp.length + 2 * inflate, fp.width + 2 * inflate, PRISM_HEIGHT)


def pose_transform(x: float, y: float, theta: float) -> fcl.Transform:
    """An fcl transform for a planar pose (rotation about z)."""
    c, s = math.cos(theta / 2), math.sin(theta / 2)
    return fcl.Transform(np.array([c, 0.0, 0.0, s]), np.array([x, y, 0.0]))


def footprint_object(
    fp: Footprint, x: float, y: float, theta: float, inflate: float = 0.0
) -> fcl.CollisionObject:
    """A collision object for a robot with footprint `fp` at pose (x, y, theta)."""
    return fcl.CollisionObject(footprint_geometry(fp, inflate), pose_transform(x, y, theta))


def footprint_polygon(fp: Footprint, x: float, y: float, theta: float) -> np.ndarray:
    """Corner points (k, 2) of the footprint at a pose; a circle is a 16-gon."""
    if fp.shape == "circle":
        a = np.linspace(0, 2 * math.pi, 16, endpoint=False)
        return np.stack([x + fp.radius * np.cos(a), y + fp.radius * np.sin(a)], axis=1)
    hl, hw = fp.length / 2, fp.width / 2
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    c, s = math.cos(theta), math.sin(theta)
    rot = np.array([[c, -s], [s, c]])
    return local @ rot.T + np.array([x, y])


def objects_collide(a: fcl.CollisionObject, b: fcl.CollisionObject) -> bool:
    return bool(fcl.collide(a, b, fcl.CollisionRequest(), fcl.CollisionResult()))


def objects_distance(a: fcl.CollisionObject, b: fcl.CollisionObject) -> float:
    """Separation distance (<= 0 when overlapping)."""
    return float(fcl.distance(a, b, fcl.DistanceRequest(), fcl.DistanceResult()))


def overlap(fp_a: Footprint, a: PoseT, fp_b: Footprint, b: PoseT, margin: float) -> bool:
    """Whether footprint `fp_a` at `a`, grown by `margin`, overlaps `fp_b` at `b`."""
    reach = fp_a.bounding_radius + fp_b.bounding_radius + margin
    if math.hypot(a[0] - b[0], a[1] - b[1]) > reach:
        return False  # cheap bounding-circle test first; fcl only for near pairs
    return objects_collide(footprint_object(fp_a, *a, inflate=margin),
                           footprint_object(fp_b, *b))


def swept(a: PoseT, b: PoseT, step: float = 0.05) -> list[PoseT]:
    """Poses from `a` to `b` (excluded `a`, included `b`) at most `step` m / 0.1 rad apart."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    dth = wrap_angle(b[2] - a[2])  # the way the agent turns (kinematics.advance)
    n = max(1, math.ceil(max(math.hypot(dx, dy) / step, abs(dth) / 0.1)))
    return [(a[0] + dx * k / n, a[1] + dy * k / n, a[2] + dth * k / n) for k in range(1, n + 1)]


__all__ = [
    "PoseT", "footprint_geometry", "footprint_object", "footprint_polygon", "objects_collide",
    "objects_distance", "overlap", "pose_transform", "swept",
]
