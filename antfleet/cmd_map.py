"""`antfleet map`: the fleet's map as the dispatcher loads it (offline): stations, docks, a PNG."""

from __future__ import annotations

import argparse
import json
import re
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from antfleet.cli import CliError

if TYPE_CHECKING:
    from planner.errors import MapError
    from planner.grid import OccupancyGrid
    from planner.roadmap import Roadmap
    from schemas.mapspec import MovingAiMapSpec, RosMapSpec, WarehouseMapSpec

    Spec = WarehouseMapSpec | RosMapSpec | MovingAiMapSpec

DPI = 120


@dataclass(frozen=True)
class Place:
    """A station or dock: where the map defines it and the roadmap node it snaps to."""

    name: str
    kind: str  # "station" or "dock"
    x: float
    y: float
    node: int


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "map", help="list the fleet map's stations and docks (offline); draw it as a PNG",
        description="Load the fleet's map and roadmap exactly as the dispatcher does (no bus) "
        "and list every station and dock with its roadmap node.")
    p.add_argument("--config", metavar="FLEET.toml", default=None,
                   help="fleet config (default: the built-in fleet, the paper's map, 4 robots)")
    p.add_argument("--png", metavar="FILE", default=None,
                   help="also draw the map, stations and docks into FILE (default: no drawing)")
    p.add_argument("--roadmap", action="store_true",
                   help="with --png, draw the roadmap's edges in a light colour (default: off)")
    p.add_argument("--json", action="store_true",
                   help="print a JSON list instead of a table (default: table)")
    p.set_defaults(func=_run)


def place_kind(name: str) -> str:
    """Docks are the stations named dock* (planner/mapgen.py names them dock1, dock2, ...)."""
    return "dock" if name.startswith("dock") else "station"


def map_error_line(spec: Spec, exc: MapError) -> str:
    """`exc` as one line naming the spec field it comes from (map.yaml, map.path, map.<param>)."""
    msg = str(exc)
    file_field = {"ros": "map.yaml", "movingai": "map.path"}.get(spec.kind)
    if file_field is None or msg.startswith("stations:"):
        return f"map.{msg}"  # generator and station messages start with their parameter
    return f"{file_field}: {msg}"  # reader messages start with the file's path


def map_problems(spec: Spec, base_dir: Path | None) -> list[str]:
    """Problems loading `spec` (its files must exist and parse); [] when it loads."""
    from planner.errors import MapError
    from planner.maps import load_map

    try:
        load_map(spec, base_dir)
    except MapError as exc:
        return [map_error_line(spec, exc)]
    return []


def load_fleet_map(config: str | None) -> tuple[OccupancyGrid, Roadmap]:
    """The grid and roadmap the dispatcher would build for `config` (None: built-in fleet)."""
    from planner.errors import MapError
    from planner.maps import load_map
    from planner.roadmap import build_roadmap
    from schemas.config import default_fleet, load_fleet_config

    cfg = load_fleet_config(config) if config else default_fleet()
    try:
        grid = load_map(cfg.map, Path(config).parent if config else None)
    except MapError as exc:
        raise CliError(f"{config or 'built-in fleet'}: {map_error_line(cfg.map, exc)}") from None
    widest = max((r.footprint for r in cfg.robots), key=lambda f: f.bounding_radius)
    return grid, build_roadmap(grid, widest, cfg.roadmap)


def _natural(name: str) -> list[int | str]:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", name)]


def places(grid: OccupancyGrid, roadmap: Roadmap) -> list[Place]:
    """Every station and dock, in natural name order (dock2 before dock10)."""
    out = []
    for name in sorted(roadmap.stations, key=_natural):
        x, y = grid.stations.get(name) or roadmap.station_xy(name)
        out.append(Place(name, place_kind(name), x, y, roadmap.stations[name]))
    return out


def format_table(grid: OccupancyGrid, roadmap: Roadmap, rows: list[Place]) -> str:
    """A summary line, then one aligned row per station or dock."""
    docks = sum(p.kind == "dock" for p in rows)
    head = (f"map {grid.name}: {grid.width_m:g} x {grid.height_m:g} m, {grid.resolution:g} m "
            f"cells, {roadmap.node_count} roadmap nodes; {len(rows) - docks} stations, "
            f"{docks} docks")
    cells = [("name", "kind", "x", "y", "node")]
    cells += [(p.name, p.kind, f"{p.x:.2f}", f"{p.y:.2f}", str(p.node)) for p in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(5)]
    lines = ["  ".join(c.ljust(w) if i < 2 else c.rjust(w)
                       for i, (c, w) in enumerate(zip(r, widths, strict=True))).rstrip()
             for r in cells]
    return "\n".join([head, *lines])


def draw_map(grid: OccupancyGrid, roadmap: Roadmap | None, rows: list[Place],
             path: str) -> None:
    """PNG of the occupancy (black = occupied), optionally the roadmap, stations and docks."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    aspect = grid.height_m / grid.width_m
    fig = Figure(figsize=(8.0, min(16.0, max(3.0, 8.0 * aspect))))
    FigureCanvasAgg(fig)  # files only: no pyplot, no display
    ax = fig.add_subplot()
    ox, oy = grid.origin
    ax.imshow(grid.occupied, cmap="Greys", origin="lower", interpolation="nearest", vmin=0,
              vmax=1, extent=(ox, ox + grid.width_m, oy, oy + grid.height_m))
    if roadmap is not None and roadmap.graph.number_of_edges():
        segs = [roadmap.positions[[u, v]] for u, v in roadmap.graph.edges]
        ax.add_collection(LineCollection(segs, colors="lightsteelblue", linewidths=0.4))
    for kind, marker, color in (("station", "s", "tab:blue"), ("dock", "^", "tab:orange")):
        mine = [p for p in rows if p.kind == kind]
        if mine:
            ax.scatter([p.x for p in mine], [p.y for p in mine], marker=marker, color=color,
                       s=16, zorder=3, label=f"{kind}s ({len(mine)})")
        for p in mine:
            ax.annotate(p.name, (p.x, p.y), fontsize=6, xytext=(3, 3),
                        textcoords="offset points")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"Map {grid.name}")
    if rows:
        ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    try:
        fig.savefig(path, dpi=DPI, format="png")
    except OSError as exc:
        raise CliError(f"--png: {path}: cannot write ({exc.strerror or exc})") from None


def _run(args: argparse.Namespace) -> int:
    if args.roadmap and not args.png:
        raise CliError("--roadmap only applies with --png")
    grid, roadmap = load_fleet_map(args.config)
    rows = places(grid, roadmap)
    print(json.dumps([asdict(p) for p in rows], indent=2) if args.json
          else format_table(grid, roadmap, rows))
    if args.png:
        draw_map(grid, roadmap if args.roadmap else None, rows, args.png)
        if not args.json:
            print(f"wrote {args.png}")
    return 0
