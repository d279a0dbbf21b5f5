"""An independent overlap check for the tests: separating axes on footprint polygons."""

from __future__ import annotations

import numpy as np

from planner.footprint import footprint_polygon
from schemas.config import Footprint


def polygons_overlap(p: np.ndarray, q: np.ndarray) -> bool:
    """Convex polygons (k, 2) overlap iff no edge normal of either separates them."""
    for poly in (p, q):
        edges = np.roll(poly, -1, axis=0) - poly
        for ex, ey in edges:
            axis = np.array([-ey, ex])
            a, b = p @ axis, q @ axis
            if a.max() < b.min() or b.max() < a.min():
                return False
    return True


def footprints_overlap(fp_a: Footprint, a: tuple[float, float, float], fp_b: Footprint,
                       b: tuple[float, float, float]) -> bool:
    return polygons_overlap(footprint_polygon(fp_a, *a), footprint_polygon(fp_b, *b))
