"""MovingAI MAPF benchmarks (Stern et al., SoCS 2019) as MapfProblems on a 4-connected grid.

The `.map` reader is `planner.movingai.read_movingai`; this module adds the
`.scen` reader and the grid graph: one node per free cell, numbered row by row
from the top (MovingAI's y), edges to the free 4-neighbours.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner.errors import MapError
from planner.mapf.problem import DEFAULT_MAX_STEPS, MapfAgent, MapfProblem
from planner.movingai import read_movingai


@dataclass(frozen=True, eq=False)
class GridGraph:
    """Free cells of a grid as graph nodes; `ids[y, x]` is the node (-1: blocked)."""

    ids: np.ndarray  # (height, width), y = 0 is the top row, as in MovingAI
    cells: tuple[tuple[int, int], ...]  # node -> (x, y)
    adjacency: tuple[tuple[int, ...], ...]

    def node_at(self, x: int, y: int) -> int:
        h, w = self.ids.shape
        if not (0 <= x < w and 0 <= y < h) or self.ids[y, x] < 0:
            raise MapError(f"cell ({x}, {y}) is blocked or outside the {w} x {h} grid")
        return int(self.ids[y, x])


def grid_graph(free: np.ndarray) -> GridGraph:
    """The 4-connected graph of `free` (a boolean array, row 0 = top)."""
    free = np.asarray(free, dtype=bool)
    ids = np.full(free.shape, -1, dtype=np.int64)
    ys, xs = np.nonzero(free)  # row-major: numbering row by row
    ids[ys, xs] = np.arange(len(ys))
    ids.flags.writeable = False
    h, w = free.shape
    adjacency = []
    for y, x in zip(ys.tolist(), xs.tolist(), strict=True):
        nbrs = [int(ids[y + dy, x + dx]) for dx, dy in ((0, -1), (-1, 0), (1, 0), (0, 1))
                if 0 <= x + dx < w and 0 <= y + dy < h and ids[y + dy, x + dx] >= 0]
        adjacency.append(tuple(nbrs))
    cells = tuple(zip(xs.tolist(), ys.tolist(), strict=True))
    return GridGraph(ids, cells, tuple(adjacency))


def read_grid(path: str | Path) -> GridGraph:
    """The grid graph of a MovingAI `.map` file."""
    grid = read_movingai(path)
    return grid_graph(~grid.occupied[::-1])  # OccupancyGrid keeps row 0 at the bottom


@dataclass(frozen=True)
class ScenRow:
    """One `.scen` line: an agent's start and goal cells (x, y), and its octile length."""

    bucket: int
    map_name: str
    width: int
    height: int
    start: tuple[int, int]
    goal: tuple[int, int]
    optimal: float


def read_scen(path: str | Path) -> tuple[ScenRow, ...]:
    """Rows of a `version 1` MovingAI scenario file, in file order (row k = agent k)."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as e:
        raise MapError(f"{path}: cannot read ({e.strerror})") from None
    if not lines or lines[0].split() != ["version", "1"]:
        raise MapError(f"{path}: first line must be 'version 1' (not a .scen file)")
    rows = []
    for k, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        f = line.split("\t") if "\t" in line else line.split()
        if len(f) != 9:
            raise MapError(f"{path}:{k}: {len(f)} fields, a scenario row has 9")
        try:
            rows.append(ScenRow(int(f[0]), f[1], int(f[2]), int(f[3]), (int(f[4]), int(f[5])),
                                (int(f[6]), int(f[7])), float(f[8])))
        except ValueError:
            raise MapError(f"{path}:{k}: non-numeric field in {line!r}") from None
    return tuple(rows)


def scen_problem(grid: GridGraph, rows: tuple[ScenRow, ...], agents: int,
                 window: int | None = None,
                 max_steps: int = DEFAULT_MAX_STEPS) -> MapfProblem:
    """The first `agents` rows of a scenario on `grid` (agent ids 'a0', 'a1', ...)."""
    if not 0 <= agents <= len(rows):
        raise MapError(f"agents: {agents} requested, the scenario has {len(rows)} rows")
    h, w = grid.ids.shape
    out = []
    for k, r in enumerate(rows[:agents]):
        if (r.width, r.height) != (w, h):
            raise MapError(f"scenario row {k} is for a {r.width} x {r.height} map, "
                           f"the grid is {w} x {h}")
        out.append(MapfAgent(f"a{k}", grid.node_at(*r.start), grid.node_at(*r.goal)))
    return MapfProblem(grid.adjacency, tuple(out), None, window, max_steps)


__all__ = ["GridGraph", "ScenRow", "grid_graph", "read_grid", "read_scen", "scen_problem"]
