"""A* on the 8-connected occupancy grid with the octile heuristic (Hart, Nilsson, Raphael 1968).

The robot is a disk of its footprint's bounding radius (it rotates in place, so
the disk is what it sweeps); the grid is inflated by that radius plus half a cell
diagonal, so every move between two free cell centres is collision-free. With a
consistent heuristic and a closed set, the path is the shortest on this graph.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from planner.baselines.gridutil import GridFrame
from planner.baselines.result import NoPathError, PathResult, polyline_length

SQRT2 = math.sqrt(2.0)
_MOVES = [(-1, 0, 1.0), (1, 0, 1.0), (0, -1, 1.0), (0, 1, 1.0),
          (-1, -1, SQRT2), (-1, 1, SQRT2), (1, -1, SQRT2), (1, 1, SQRT2)]


def octile(dr: int, dc: int) -> float:
    """Octile distance in cells: the exact 8-connected distance with no obstacles."""
    a, b = abs(dr), abs(dc)
    return max(a, b) + (SQRT2 - 1.0) * min(a, b)


def astar_grid(
    frame: GridFrame, start: tuple[float, float], goal: tuple[float, float],
    max_expansions: int = 2_000_000,
) -> PathResult:
    """Shortest 8-connected path between the cells of `start` and `goal` (metres).

    The returned polyline starts at `start`, runs through cell centres and ends at
    `goal`; collinear cells are merged. Raises NoPathError when the goal is not
    reachable or the expansion budget runs out, StartBlockedError when either end
    is inside the inflated obstacles.
    """
    sr, sc = frame.attach(start[0], start[1], "start")
    gr, gc = frame.attach(goal[0], goal[1], "goal")
    rows, cols = frame.shape
    blocked = frame.blocked
    n = rows * cols
    g = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=bool)
    s, t = sr * cols + sc, gr * cols + gc
    g[s] = 0.0
    # Heap entries (f, -g, idx): ties broken towards deeper nodes, which expands fewer.
    heap: list[tuple[float, float, int]] = [(octile(sr - gr, sc - gc), 0.0, s)]
    expansions = 0
    while heap:
        _, _, u = heapq.heappop(heap)
        if closed[u]:
            continue
        closed[u] = True
        expansions += 1
        if u == t:
            break
        if expansions > max_expansions:
            raise NoPathError(f"A*: expansion budget {max_expansions} exhausted "
                              f"from {start} to {goal}")
        ur, uc = divmod(u, cols)
        gu = g[u]
        for dr, dc, w in _MOVES:
            vr, vc = ur + dr, uc + dc
            if vr < 0 or vc < 0 or vr >= rows or vc >= cols or blocked[vr, vc]:
                continue
            v = vr * cols + vc
            if closed[v]:
                continue
            gv = gu + w
            if gv < g[v]:
                g[v] = gv
                parent[v] = u
                heapq.heappush(heap, (gv + octile(vr - gr, vc - gc), -gv, v))
    else:
        raise NoPathError(f"A*: goal {goal} not reachable from {start} "
                          f"(inflated by {frame.radius:.2f} m)")
    cells = []
    u = t
    while u != -1:
        cells.append(divmod(int(u), cols))
        u = int(parent[u])
    cells.reverse()
    xy = _compress([frame.center(r, c) for r, c in cells])
    pts = _attach_ends(frame, np.asarray(xy, dtype=float), start, goal)
    return PathResult(xy=pts, length=polyline_length(pts), expansions=expansions)


def _attach_ends(
    frame: GridFrame, xy: np.ndarray, start: tuple[float, float], goal: tuple[float, float]
) -> np.ndarray:
    """Put the exact endpoints on the path; drop the end cell centres when the segment that
    bypasses them is free (no stub, no spurious turn)."""
    pts = [np.asarray(start, dtype=float), *xy, np.asarray(goal, dtype=float)]
    if len(pts) >= 3 and frame.segment_clear(pts[0], pts[2]):
        del pts[1]
    if len(pts) >= 3 and frame.segment_clear(pts[-3], pts[-1]):
        del pts[-2]
    return np.array(pts)


def _compress(pts: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Drop interior points where the direction does not change."""
    if len(pts) < 3:
        return pts
    out = [pts[0]]
    for i in range(1, len(pts) - 1):
        d1 = (pts[i][0] - out[-1][0], pts[i][1] - out[-1][1])
        d2 = (pts[i + 1][0] - pts[i][0], pts[i + 1][1] - pts[i][1])
        if abs(d1[0] * d2[1] - d1[1] * d2[0]) > 1e-12 or d1[0] * d2[0] + d1[1] * d2[1] < 0:
            out.append(pts[i])
    out.append(pts[-1])
    return out


__all__ = ["astar_grid", "octile"]
