"""`antfleet schemas` and `antfleet validate`."""

from __future__ import annotations

import argparse
from pathlib import Path

from schemas.export import export_schemas
from schemas.validate import validate_file

MAP_FORMATS = """\
A map spec file is TOML (.toml) or JSON (any other name) with a [map] table, whose
kind is required, and an optional [roadmap] table (lattice_m, connectivity,
clearance_m). Relative paths are taken from the spec file's folder.

[map] kind = "warehouse": the paper's generated warehouse (width_m, height_m,
  resolution, shelf_rows, shelves_per_row, aisle_m, docks, ...; see deploy/fleet.toml),
  with stations s01, s02, ... at the shelves and docks dock1, dock2, ... along the
  bottom wall.
[map] kind = "ros", yaml = "site.yaml": a ROS map_server map. The YAML is flat
  `key: value` lines ([a, b] lists, # comments) and needs image, resolution (m per
  cell), origin = [x, y, yaw] with yaw 0, negate (0 or 1), occupied_thresh and
  free_thresh (0 <= free_thresh <= occupied_thresh <= 1); mode = trinary (default),
  scale or raw is optional; other keys are ignored. image is a PGM file, P5 (binary,
  8 or 16 bit) or P2 (ASCII), relative to the YAML's folder; other image formats
  (PNG, ...) are refused. A cell is free only when occ < free_thresh, where occ =
  (255 - pixel) / 255, or pixel / 255 with negate (raw mode: pixel 0); unknown cells
  count as occupied.
[map] kind = "movingai", path = "room.map", resolution = 1.0 (m per cell): a
  MovingAI grid: header lines `type octile`, `height H`, `width W`, then `map` and
  H rows of W cells; . G S are free, @ O T W are blocked; the first row is the top
  and the origin is (0, 0).
Stations: ROS and MovingAI maps bring none; declare them in [map] as
  stations = [{name = "a", x = 1.0, y = 2.0}, ...] (metres, map frame); on the
  warehouse map they are added to the generated ones. Names must be unique; a name
  starting with "dock" is listed as a dock by `antfleet map`.

Checked: every field, then the map is loaded as the dispatcher loads it, so the
YAML, its image and the .map file must exist and be readable and must parse.
Snapping stations to the roadmap needs the robots' footprint: `antfleet map
--config FLEET.toml` checks that. Prints OK, or one line per problem naming the
field (e.g. map.yaml: ...), exit 1."""

KINDS = {
    "order": ("an order or a batch {\"orders\": [...]} (JSON, or TOML for .toml)", None),
    "config": ("a fleet config (TOML for .toml, else JSON); its map is loaded as for "
               "`validate map`, relative paths from the config's folder", None),
    "map": ("a map spec file: warehouse, ROS map_server YAML + PGM, or MovingAI .map",
            MAP_FORMATS),
}


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("schemas", help="export the JSON Schema of every message and file")
    p.add_argument("--out", required=True, metavar="DIR")
    p.set_defaults(func=_schemas)

    v = sub.add_parser("validate", help="check an order, fleet config or map file",
                       description="Check a file; print OK, or one line per problem naming "
                       "the field (exit 1).")
    kinds = v.add_subparsers(dest="kind", metavar="KIND", required=True)
    for kind, (help_text, epilog) in KINDS.items():
        k = kinds.add_parser(kind, help=help_text, description=f"Check {help_text}.",
                             epilog=epilog, formatter_class=argparse.RawDescriptionHelpFormatter)
        k.add_argument("file", metavar="FILE")
        k.set_defaults(func=_validate)


def _schemas(args: argparse.Namespace) -> int:
    paths = export_schemas(args.out)
    print(f"wrote {len(paths)} schemas to {args.out}")
    return 0


def _map_problems(kind: str, path: Path) -> list[str]:
    """Problems loading the map that a valid config or map file names (its files, their
    contents): validate_file checks the fields only, never opens the files they name."""
    from antfleet.cmd_map import map_problems
    from schemas.config import FleetConfig
    from schemas.mapspec import MapFile
    from schemas.validate import load_document

    model = FleetConfig if kind == "config" else MapFile
    spec = model.model_validate(load_document(path)).map
    return map_problems(spec, path.parent)


def _validate(args: argparse.Namespace) -> int:
    problems = validate_file(args.kind, args.file)
    if not problems and args.kind in ("config", "map"):
        problems = _map_problems(args.kind, Path(args.file))
    if not problems:
        print("OK")
        return 0
    for line in problems:
        print(line)
    return 1
