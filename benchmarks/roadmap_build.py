"""Roadmap build time: the paper's map and the two MovingAI warehouse maps (issue 2 target:
the paper map well under a second).

    .venv/bin/python -m benchmarks.roadmap_build [--repeat 5]

The MovingAI warehouses have 1-cell aisles, so they are read at 1 m per cell and
planned for a disc robot of radius 0.4 m on a 1 m lattice (one node per free cell
centre, 0.1 m to spare on each side of an aisle). They are read from
../shared/benchmarks/mapf/maps (relative to the repo root) and skipped when absent.
Writes bench-out/roadmap_build.json. Wall-clock on a shared machine: noisy.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script: make the repo importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import median_seconds, print_table, shared_benchmarks, write_json
from planner.grid import OccupancyGrid
from planner.mapgen import generate_warehouse
from planner.movingai import read_movingai
from planner.obstacles import merge_cells
from planner.roadmap import build_roadmap
from schemas.config import Footprint
from schemas.mapspec import RoadmapSpec, WarehouseMapSpec

MOVINGAI = ("warehouse-10-20-10-2-1", "warehouse-20-40-10-2-1")
MOVINGAI_FOOTPRINT = Footprint(shape="circle", radius=0.4)
MOVINGAI_SPEC = RoadmapSpec(lattice_m=1.0)


def _cases() -> list[tuple[str, OccupancyGrid, Footprint, RoadmapSpec, str]]:
    cases = [
        ("paper 20x20 m", generate_warehouse(WarehouseMapSpec()), Footprint(), RoadmapSpec(),
         "0.6x0.4 m robot, 0.5 m lattice"),
        ("paper + 20 boxes", generate_warehouse(WarehouseMapSpec(extra_obstacles=20, seed=1)),
         Footprint(), RoadmapSpec(), "0.6x0.4 m robot, 0.5 m lattice"),
    ]
    maps = shared_benchmarks("mapf", "maps")
    if maps is None:
        print("../shared/benchmarks/mapf/maps is absent: MovingAI maps skipped")
        return cases
    for name in MOVINGAI:
        grid = read_movingai(maps / f"{name}.map", resolution=1.0)
        cases.append((name, grid, MOVINGAI_FOOTPRINT, MOVINGAI_SPEC,
                      "1 m cells, r=0.4 m disc, 1 m lattice"))
    return cases


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="builds per map (median reported)")
    args = ap.parse_args(argv)
    rows: list[dict[str, Any]] = []
    for name, grid, fp, spec, setup in _cases():
        def build(g: OccupancyGrid = grid, f: Footprint = fp, s: RoadmapSpec = spec) -> object:
            return build_roadmap(g, f, s)

        median, samples = median_seconds(build, args.repeat)
        rm = build_roadmap(grid, fp, spec)
        rows.append({
            "map": name,
            "grid": f"{grid.rows}x{grid.cols}",
            "res_m": grid.resolution,
            "boxes": len(merge_cells(grid.occupied)),
            "nodes": rm.node_count,
            "edges": rm.graph.number_of_edges(),
            "stations": len(rm.stations),
            "build_s": median,
            "samples_s": samples,
            "setup": setup,
        })
    print_table(rows, ["map", "grid", "res_m", "boxes", "nodes", "edges", "stations", "build_s",
                       "setup"])
    path = write_json("roadmap_build", {"repeat": args.repeat, "results": rows})
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
