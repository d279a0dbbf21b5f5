"""RRT* (Karaman and Frazzoli 2011) on the inflated occupancy grid, plus shortcut smoothing.

The robot is the disk of its bounding radius, as for A* (`GridFrame`), so an edge
is valid when `GridFrame.segment_free` accepts it (edges at the two ends get the
exact `segment_clear`). The tree grows for exactly
`samples` samples (no early exit: RRT* improves its solution as it goes and the
paper reports it at a fixed budget), with goal bias, steering by at most `eta`,
choose-parent and rewiring inside the radius
r = min(eta, gamma * sqrt(log n / n)), gamma = 2 sqrt(1.5 * free area / pi)
(gamma_RRT* for the plane), and cost changes propagated to the rewired subtree.
`shortcut` is the separately reported smoothing variant: greedy line-of-sight
shortcuts on the final path (the farthest visible vertex, repeatedly).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.baselines.gridutil import GridFrame
from planner.baselines.result import NoPathError, PathResult, polyline_length


@dataclass(frozen=True)
class RrtStarParams:
    samples: int = 2000
    eta: float = 1.5  # m, steering step and largest rewiring radius
    goal_bias: float = 0.05

    def __post_init__(self) -> None:
        if self.samples < 1:
            raise ValueError(f"samples must be >= 1 (got {self.samples})")
        if not (math.isfinite(self.eta) and self.eta > 0):
            raise ValueError(f"eta must be a positive number of metres (got {self.eta})")
        if not 0.0 <= self.goal_bias < 1.0:
            raise ValueError(f"goal_bias must lie in [0, 1) (got {self.goal_bias})")


def rrt_star(
    frame: GridFrame, start: tuple[float, float], goal: tuple[float, float],
    rng: np.random.Generator, params: RrtStarParams | None = None,
) -> PathResult:
    """The cheapest start-goal path in the tree after `samples` samples.

    Raises StartBlockedError when an end is inside the inflated obstacles and
    NoPathError when no tree node connected to the goal within the budget.
    """
    p = params or RrtStarParams()
    frame.attach(start[0], start[1], "start")  # raises when an end is not clear
    frame.attach(goal[0], goal[1], "goal")
    s, g = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)

    def edge_ok(i: int, a: np.ndarray, b: np.ndarray) -> bool:
        # Edges at the start (node 0) or the goal may begin in a cell the conservative
        # inflation blocks; they get the exact check (GridFrame.attach explains why).
        return frame.segment_clear(a, b) if i == 0 else frame.segment_free(a, b)

    if frame.segment_clear(s, g):
        xy = np.array([s, g])
        return PathResult(xy, polyline_length(xy), 0)
    rows, cols = frame.shape
    lo = np.array([frame.x0, frame.y0])
    hi = lo + np.array([cols, rows]) * frame.resolution
    free_area = float((~frame.blocked).sum()) * frame.resolution ** 2
    gamma = 2.0 * math.sqrt(1.5 * free_area / math.pi)
    cap = p.samples + 1
    xy = np.empty((cap, 2))
    cost = np.empty(cap)
    parent = np.full(cap, -1, dtype=np.int64)
    children: list[list[int]] = [[]]
    xy[0], cost[0], n = s, 0.0, 1
    best_cost, best_node = math.inf, -1
    for _ in range(p.samples):
        q = g if rng.random() < p.goal_bias else lo + rng.random(2) * (hi - lo)
        d_all = np.hypot(xy[:n, 0] - q[0], xy[:n, 1] - q[1])
        near_i = int(np.argmin(d_all))
        d = float(d_all[near_i])
        if d < 1e-9:
            continue
        new = xy[near_i] + (q - xy[near_i]) * min(1.0, p.eta / d)
        if not frame.free_xy(new[0], new[1]) or not edge_ok(near_i, xy[near_i], new):
            continue
        radius = min(p.eta, gamma * math.sqrt(math.log(n + 1) / (n + 1)))
        dn = np.hypot(xy[:n, 0] - new[0], xy[:n, 1] - new[1])
        near = np.nonzero(dn <= radius)[0]
        # Choose parent: the cheapest neighbour with a free edge (the nearest is one).
        par, c_new = near_i, cost[near_i] + float(dn[near_i])
        for j in near[np.argsort(cost[near] + dn[near])]:
            cj = cost[j] + float(dn[j])
            if cj >= c_new:
                break
            if edge_ok(int(j), xy[j], new):
                par, c_new = int(j), cj
                break
        k = n
        xy[k], cost[k], parent[k] = new, c_new, par
        children.append([])
        children[par].append(k)
        n += 1
        # Rewire: neighbours that are cheaper through the new node.
        for j in near:
            j = int(j)
            cj = c_new + float(dn[j])
            if j == par or cj >= cost[j] - 1e-12 or not frame.segment_free(new, xy[j]):
                continue
            children[int(parent[j])].remove(j)
            parent[j] = k
            children[k].append(j)
            _propagate(j, cj - cost[j], cost, children)
        dg = float(np.hypot(*(g - new)))
        if dg <= p.eta and c_new + dg < best_cost and frame.segment_clear(new, g):
            best_cost, best_node = c_new + dg, k
    # Rewiring may have lowered the cost of nodes that reach the goal; rescan them all.
    dg_all = np.hypot(xy[:n, 0] - g[0], xy[:n, 1] - g[1])
    for j in np.argsort(cost[:n] + dg_all):
        j = int(j)
        if dg_all[j] > p.eta or cost[j] + dg_all[j] >= best_cost:
            break
        if frame.segment_clear(xy[j], g):
            best_cost, best_node = float(cost[j] + dg_all[j]), j
            break
    if best_node < 0:
        raise NoPathError(f"RRT*: no path from {tuple(s)} to {tuple(g)} after {p.samples} samples")
    chain = [g]
    u = best_node
    while u != -1:
        chain.append(xy[u].copy())
        u = int(parent[u])
    chain.reverse()
    path = np.array(chain)
    return PathResult(path, polyline_length(path), p.samples)


def _propagate(root: int, delta: float, cost: np.ndarray, children: list[list[int]]) -> None:
    stack = [root]
    while stack:
        u = stack.pop()
        cost[u] += delta
        stack.extend(children[u])


def shortcut(frame: GridFrame, xy: np.ndarray) -> np.ndarray:
    """Greedy line-of-sight smoothing: from each vertex jump to the farthest visible one."""
    pts = np.asarray(xy, dtype=float)
    if len(pts) < 3:
        return pts.copy()
    out = [pts[0]]
    i = 0
    while i < len(pts) - 1:
        j = len(pts) - 1
        while j > i + 1 and not frame.segment_clear(pts[i], pts[j]):
            j -= 1
        out.append(pts[j])
        i = j
    return np.array(out)


__all__ = ["RrtStarParams", "rrt_star", "shortcut"]
