"""MovingAI benchmark grids (`.map`, https://movingai.com/benchmarks/formats.html)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from planner.errors import MapError
from planner.grid import OccupancyGrid

FREE_CHARS = frozenset(".GS")
BLOCKED_CHARS = frozenset("@OTW")  # W (water) is passable only from water: blocked for robots


def read_movingai(path: str | Path, resolution: float = 1.0) -> OccupancyGrid:
    """Load a `type octile` map; each cell is `resolution` metres and the first row is the top."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as e:
        raise MapError(f"{path}: cannot read ({e.strerror})") from None
    header: dict[str, str] = {}
    i = 0
    while i < len(lines) and lines[i].strip() != "map":
        key, _, value = lines[i].strip().partition(" ")
        if key:
            header[key] = value.strip()
        i += 1
    if i == len(lines):
        raise MapError(f"{path}: no 'map' line (not a MovingAI .map file)")
    if header.get("type") != "octile":
        raise MapError(f"{path}: type must be 'octile' (got {header.get('type')!r})")
    try:
        height, width = int(header["height"]), int(header["width"])
    except (KeyError, ValueError):
        raise MapError(f"{path}: header needs integer 'height' and 'width' lines") from None
    if height <= 0 or width <= 0:
        raise MapError(f"{path}: height and width must be positive (got {height} x {width})")
    body = lines[i + 1 : i + 1 + height]
    if len(body) < height:
        raise MapError(f"{path}: {len(body)} map rows, header says height {height}")
    occ = np.zeros((height, width), dtype=bool)
    for k, row in enumerate(body):
        row = row.rstrip("\r\n")
        if len(row) != width:
            raise MapError(f"{path}:{i + 2 + k}: row has {len(row)} cells, width is {width}")
        bad = set(row) - FREE_CHARS - BLOCKED_CHARS
        if bad:
            raise MapError(f"{path}:{i + 2 + k}: unknown cell characters {sorted(bad)}")
        occ[height - 1 - k] = [ch in BLOCKED_CHARS for ch in row]
    return OccupancyGrid(occ, resolution, (0.0, 0.0), {}, path.stem)


__all__ = ["read_movingai"]
