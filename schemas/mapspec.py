"""Where the fleet's map comes from, and how its roadmap is built."""

from __future__ import annotations

from typing import Annotated, Literal, Self

from pydantic import Field, model_validator

from schemas.common import Finite, Id, Positive, StrictModel


class StationSpec(StrictModel):
    """A named station given by coordinates (snapped to the nearest reachable roadmap node)."""

    name: Id
    x: Finite
    y: Finite


class WarehouseMapSpec(StrictModel):
    """The paper's warehouse (sec. III): outer walls, shelf rows with aisles, stations, docks."""

    kind: Literal["warehouse"] = "warehouse"
    width_m: Annotated[float, Field(gt=2.0, le=500.0, allow_inf_nan=False)] = 20.0
    height_m: Annotated[float, Field(gt=2.0, le=500.0, allow_inf_nan=False)] = 20.0
    resolution: Annotated[float, Field(gt=0.005, le=2.0, allow_inf_nan=False)] = 0.1
    seed: Annotated[int, Field(ge=0)] = 0
    wall_m: Annotated[float, Field(gt=0.0, le=5.0, allow_inf_nan=False)] = 0.2
    shelf_rows: Annotated[int, Field(ge=0, le=100)] = 4
    shelf_depth_m: Annotated[float, Field(gt=0.0, le=10.0, allow_inf_nan=False)] = 1.0
    shelf_length_m: Annotated[float, Field(gt=0.0, le=200.0, allow_inf_nan=False)] = 5.0
    shelves_per_row: Annotated[int, Field(ge=1, le=50)] = 2
    aisle_m: Annotated[float, Field(gt=0.0, le=20.0, allow_inf_nan=False)] = 2.5
    cross_aisle_m: Annotated[float, Field(gt=0.0, le=20.0, allow_inf_nan=False)] = 2.0
    stations_per_shelf: Annotated[int, Field(ge=0, le=50)] = 2
    docks: Annotated[int, Field(ge=0, le=50)] = 4
    extra_obstacles: Annotated[int, Field(ge=0, le=200)] = 0
    stations: Annotated[list[StationSpec], Field(max_length=10000)] = []


class RosMapSpec(StrictModel):
    """A ROS `map_server` map: YAML file beside its PGM image."""

    kind: Literal["ros"] = "ros"
    yaml: Annotated[str, Field(min_length=1, max_length=4096)]
    stations: Annotated[list[StationSpec], Field(max_length=10000)] = []


class MovingAiMapSpec(StrictModel):
    """A MovingAI `.map` benchmark grid; `resolution` is metres per cell."""

    kind: Literal["movingai"] = "movingai"
    path: Annotated[str, Field(min_length=1, max_length=4096)]
    resolution: Annotated[float, Field(gt=0.005, le=10.0, allow_inf_nan=False)] = 1.0
    stations: Annotated[list[StationSpec], Field(max_length=10000)] = []


MapSpec = Annotated[WarehouseMapSpec | RosMapSpec | MovingAiMapSpec, Field(discriminator="kind")]


class RoadmapSpec(StrictModel):
    """Lattice roadmap parameters (DESIGN.md "Planning model")."""

    lattice_m: Annotated[float, Field(gt=0.01, le=10.0, allow_inf_nan=False)] = 0.5
    connectivity: Literal[4, 8] = 8
    clearance_m: Annotated[float, Field(ge=0.0, le=5.0, allow_inf_nan=False)] = 0.0
    smoothing: Literal["none", "shortcut", "blend"] = "none"
    """How legs are driven (issue 20). "none": the lattice path, stop-turn-go at every
    corner. "shortcut": the lattice path cut to fewer any-angle straight runs
    (planner/smoothing.py), each proven clear for the robot's bounding disc, still
    stop-turn-go. "blend": the shortcut with its corners rounded into arcs the robot
    drives without stopping, as tight as `Kinematics.max_curvature` and as fast as its
    yaw-rate and lateral-acceleration limits allow (planner/blending.py); a corner whose
    arc does not fit or is not clear is still turned in place. The leg tables are timed
    and scored on the path driven, and plans carry it. `benchmarks/smoothing.py`
    measures the three."""


class MapFile(StrictModel):
    """A map spec file, as `antfleet validate map` checks it."""

    map: MapSpec
    roadmap: RoadmapSpec = RoadmapSpec()

    @model_validator(mode="after")
    def _unique_stations(self) -> Self:
        names = [s.name for s in self.map.stations]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"station names repeated: {sorted(dup)}")
        return self


__all__ = [
    "MapFile", "MapSpec", "MovingAiMapSpec", "Positive", "RoadmapSpec", "RosMapSpec",
    "StationSpec", "WarehouseMapSpec",
]
