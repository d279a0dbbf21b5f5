"""The fleet configuration (`deploy/fleet.toml`): map, robots, planner, services."""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path
from typing import Annotated, Literal, Self

from pydantic import Field, ValidationError, field_validator, model_validator

from schemas.common import Id, Positive, StrictModel, format_errors
from schemas.errors import DecodeError, SchemaError
from schemas.keys import DEFAULT_CLIENT, RESERVED_CLIENT_ID
from schemas.mapspec import MapSpec, RoadmapSpec, WarehouseMapSpec
from schemas.robot import Pose2D

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


class Kinematics(StrictModel):
    """Differential-drive limits. A corner is turned in place (so it costs time), or, on
    blended legs (`[roadmap] smoothing = "blend"`), driven as an arc no tighter than
    `max_curvature` (1/m) at a speed whose yaw rate stays within `rotation_rate` and
    whose lateral acceleration within `max_lateral_accel` (m/s^2)."""

    max_speed: Annotated[float, Field(gt=0.0, le=10.0, allow_inf_nan=False)] = 1.0
    max_accel: Annotated[float, Field(gt=0.0, le=50.0, allow_inf_nan=False)] = 1.0
    max_decel: Annotated[float, Field(gt=0.0, le=50.0, allow_inf_nan=False)] = 1.0
    rotation_rate: Annotated[float, Field(gt=0.0, le=20.0, allow_inf_nan=False)] = math.pi / 2
    # A 0.5 m radius: the Hybrid A* baseline's minimum turning radius, a U-turn in a 2.5 m aisle.
    max_curvature: Annotated[float, Field(gt=0.0, le=100.0, allow_inf_nan=False)] = 2.0
    # About 0.1 g: a loaded cart's comfort limit; at 1 m/s it allows a 1 m radius.
    max_lateral_accel: Annotated[float, Field(gt=0.0, le=50.0, allow_inf_nan=False)] = 1.0


class Footprint(StrictModel):
    """Robot outline centred on its pose: a rectangle (length along heading) or a circle."""

    shape: Literal["rectangle", "circle"] = "rectangle"
    length: Annotated[float, Field(gt=0.0, le=10.0, allow_inf_nan=False)] = 0.6
    width: Annotated[float, Field(gt=0.0, le=10.0, allow_inf_nan=False)] = 0.4
    radius: Annotated[float, Field(gt=0.0, le=10.0, allow_inf_nan=False)] = 0.3

    @property
    def bounding_radius(self) -> float:
        if self.shape == "circle":
            return self.radius
        return math.hypot(self.length / 2, self.width / 2)


_VDA_SERIAL = r"^[A-Za-z0-9_.:-]{1,256}$"  # VDA 5050 6.3: a serialNumber's characters
_VDA_LEVEL = r"^[^/$+#\x00]{1,256}$"  # one MQTT topic level: no separator or wildcard


class VdaIdentity(StrictModel):
    """How a robot is known on VDA 5050 topics: `uagv/v2/<manufacturer>/<serial_number>/...`."""

    manufacturer: Annotated[str, Field(pattern=_VDA_LEVEL)] = "antfleet"
    serial_number: Annotated[str, Field(pattern=_VDA_SERIAL)] | None = None
    """None: the robot id (every antfleet id is a valid serial number)."""


class RobotConfig(StrictModel):
    """One robot: id, start (a pose or a station name), kinematics, footprint, yield priority.

    `park`: where it waits with nothing to do (a pose or a station/dock name that
    blocks no aisle); its start when not given. An idle robot elsewhere is sent
    there, and moved aside when it stands in another's way."""

    robot_id: Id
    start: Pose2D | Id
    park: Pose2D | Id | None = None
    kinematics: Kinematics = Kinematics()
    footprint: Footprint = Footprint()
    priority: Annotated[int, Field(ge=0, le=1000)] = 0
    vda5050: VdaIdentity = VdaIdentity()
    """Its VDA 5050 identity, for `antfleet vda5050-bridge` and `agent --vda5050`."""

    def vda_identity(self) -> tuple[str, str]:
        """(manufacturer, serialNumber) of this robot's VDA 5050 topics."""
        return self.vda5050.manufacturer, self.vda5050.serial_number or self.robot_id


class ObjectiveWeights(StrictModel):
    """w1..w4 of eq. (8); they must sum to 1."""

    w1: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)] = 0.4
    w2: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)] = 0.3
    w3: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)] = 0.15
    w4: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)] = 0.15

    @model_validator(mode="after")
    def _sum_to_one(self) -> Self:
        total = self.w1 + self.w2 + self.w3 + self.w4
        if abs(total - 1.0) > 1e-6:
            raise ValueError(f"w1+w2+w3+w4 must equal 1 (got {total:g})")
        return self


class AcoConfig(StrictModel):
    """ACO parameters: eq. (5) rho, eq. (6) alpha, eq. (7) beta/gamma."""

    n_ants: Annotated[int, Field(ge=1, le=1000)] = 20
    rho: Annotated[float, Field(gt=0.0, lt=1.0, allow_inf_nan=False)] = 0.1
    alpha: Annotated[float, Field(ge=0.0, le=100.0, allow_inf_nan=False)] = 1.0
    beta: Annotated[float, Field(ge=0.0, le=20.0, allow_inf_nan=False)] = 1.0
    gamma: Annotated[float, Field(ge=0.0, le=20.0, allow_inf_nan=False)] = 2.0
    q0: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)] = 0.9
    candidates: Annotated[int, Field(ge=1, le=500)] = 15
    max_iterations: Annotated[int, Field(ge=1, le=1_000_000)] = 2000
    time_limit_s: Annotated[float, Field(gt=0.0, le=3600.0, allow_inf_nan=False)] = 0.5
    no_improvement: Annotated[int, Field(ge=1, le=1_000_000)] = 200
    # Relative gain in the objective a solution must bring over the warm start (the plans
    # robots drive, new tasks inserted) to replace it, at equal tasks served. Near-equal
    # solutions otherwise flip tasks between robots run after run (benchmarks/dense.py
    # seed 11: one task passed between r3 and r7 eight times in 25 fleet s, and its
    # window closed with nobody there).
    switch_gain: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)] = 0.02


class PlannerConfig(StrictModel):
    weights: ObjectiveWeights = ObjectiveWeights()
    turn_threshold_rad: Annotated[
        float, Field(ge=0.0, le=math.pi, allow_inf_nan=False)
    ] = math.pi / 8
    aco: AcoConfig = AcoConfig()


class DispatcherConfig(StrictModel):
    planning_tick_s: Annotated[float, Field(gt=0.0, le=60.0, allow_inf_nan=False)] = 0.2
    behind_threshold_s: Annotated[float, Field(gt=0.0, le=3600.0, allow_inf_nan=False)] = 5.0
    accept_at_risk: bool = False
    max_open_orders: Annotated[int, Field(ge=1, le=100_000)] = 2000
    max_open_tasks: Annotated[int, Field(ge=1, le=1_000_000)] = 5000
    status_period_s: Annotated[float, Field(gt=0.0, le=60.0, allow_inf_nan=False)] = 1.0
    # Fleet s a robot whose token dropped keeps its tasks, in case it comes back and says
    # what it finished; then they are reassigned. The lease (2 s wall) already passed for a
    # frozen robot; a killed one is gone at once. The target for reassignment is 3 fleet s
    # after the drop, planning included (benchmarks/chaos.py measures it).
    suspect_s: Annotated[float, Field(ge=0.0, le=600.0, allow_inf_nan=False)] = 0.5
    # Tasks a planning run sees per live robot (at least 20 in all): held ones, then the
    # pending ones due first; 5 starved the demo (a robot held 18, new orders waited);
    # the rest wait, accepted, until robots free up (dispatcher/horizon.py).
    horizon_tasks_per_robot: Annotated[int, Field(ge=1, le=10_000)] = 25
    # Fleet s ahead a pending task's window may open and still be planned; a later one
    # stays pooled until then (planned early it only ties a robot to a wait there).
    horizon_ahead_s: Annotated[float, Field(gt=0.0, le=1e7, allow_inf_nan=False)] = 300.0
    # Fleet s a robot may stay blocked by the same robot before that counts as a deadlock
    # (a cycle of blocked robots counts at once); then one robot of it backs off to a free
    # node and the others have right of way for `yield_s` (dispatcher/deadlock.py).
    deadlock_s: Annotated[float, Field(gt=0.0, le=3600.0, allow_inf_nan=False)] = 8.0
    yield_s: Annotated[float, Field(gt=0.0, le=3600.0, allow_inf_nan=False)] = 10.0


class AgentConfig(StrictModel):
    state_rate_hz: Annotated[float, Field(gt=0.0, le=100.0, allow_inf_nan=False)] = 10.0
    horizon_s: Annotated[float, Field(gt=0.0, le=30.0, allow_inf_nan=False)] = 2.0
    blocked_replan_s: Annotated[float, Field(gt=0.0, le=600.0, allow_inf_nan=False)] = 3.0
    plan_start_tolerance_m: Annotated[float, Field(gt=0.0, le=100.0, allow_inf_nan=False)] = 0.75
    safety_margin_m: Annotated[float, Field(ge=0.0, le=5.0, allow_inf_nan=False)] = 0.05


class ClientConfig(StrictModel):
    """A client allowed to submit and cancel orders (a WMS, an operator's console).

    Its id is the last chunk of the keys it queries (`orders/submit/<client_id>`); the
    router's ACL binds each id to one certificate (deploy/secure)."""

    client_id: Id
    operator: bool = False
    """May cancel any client's orders, not only its own."""

    @field_validator("client_id")
    @classmethod
    def _not_reserved(cls, v: str) -> str:
        if v == RESERVED_CLIENT_ID:
            raise ValueError(f"{v!r} is reserved (orders/submit/status is order 'submit's "
                             "status key)")
        return v


class FleetConfig(StrictModel):
    """Everything a fleet's processes share; loaded from TOML."""

    fleet: Id = "default"
    speed: Annotated[float, Field(gt=0.0, le=1000.0, allow_inf_nan=False)] = 1.0
    endpoint: Annotated[str, Field(min_length=1, max_length=512)] = DEFAULT_ENDPOINT
    map: MapSpec = WarehouseMapSpec()
    roadmap: RoadmapSpec = RoadmapSpec()
    robots: Annotated[list[RobotConfig], Field(min_length=1, max_length=1000)]
    planner: PlannerConfig = PlannerConfig()
    dispatcher: DispatcherConfig = DispatcherConfig()
    agent: AgentConfig = AgentConfig()
    clients: Annotated[list[ClientConfig], Field(max_length=1000)] = []
    """Who may submit and cancel; empty: any client id (each owns what it submits)."""

    @model_validator(mode="after")
    def _unique_ids(self) -> Self:
        for what, ids in (("robot_id", [r.robot_id for r in self.robots]),
                          ("client_id", [c.client_id for c in self.clients])):
            dup = sorted({i for i in ids if ids.count(i) > 1})
            if dup:
                raise ValueError(f"{what} repeated: {dup}")
        agvs = [r.vda_identity() for r in self.robots]
        dup_agvs = sorted({a for a in agvs if agvs.count(a) > 1})
        if dup_agvs:
            raise ValueError(f"vda5050 (manufacturer, serial_number) repeated: {dup_agvs}")
        return self

    def client_ids(self) -> list[str]:
        """The configured clients, or the default one when none are."""
        return [c.client_id for c in self.clients] or [DEFAULT_CLIENT]

    def operator_ids(self) -> list[str]:
        """The clients that are operators (cancel any order, pause robots); on a fleet
        that lists no clients, the default one (a single machine's only user)."""
        if not self.clients:
            return [DEFAULT_CLIENT]
        return [c.client_id for c in self.clients if c.operator]

    def robot(self, robot_id: str) -> RobotConfig:
        for r in self.robots:
            if r.robot_id == robot_id:
                return r
        raise SchemaError(f"robot {robot_id!r} is not in fleet {self.fleet!r}")


def default_fleet(n_robots: int = 4, speed: float = 1.0) -> FleetConfig:
    """The built-in fleet: the paper's map and `n_robots` robots starting at the docks."""
    robots = [RobotConfig(robot_id=f"r{i + 1}", start=f"dock{i + 1}") for i in range(n_robots)]
    return FleetConfig(robots=robots, speed=speed,
                       map=WarehouseMapSpec(docks=max(4, n_robots)))


def load_fleet_config(path: str | Path) -> FleetConfig:
    """Read and validate a fleet file (TOML, or JSON as the launcher writes it).

    Errors name the file and each field.
    """
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise SchemaError(f"{p}: no such file") from None
    try:
        data = json.loads(text) if p.suffix == ".json" else tomllib.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        kind = "JSON" if p.suffix == ".json" else "TOML"
        raise DecodeError(str(p), [f"<document>: invalid {kind}: {exc}"]) from None
    try:
        return FleetConfig.model_validate(data)
    except ValidationError as exc:
        raise DecodeError(str(p), format_errors(exc)) from None


__all__ = [
    "DEFAULT_CLIENT", "AcoConfig", "AgentConfig", "ClientConfig", "DispatcherConfig",
    "FleetConfig", "Footprint", "Kinematics", "ObjectiveWeights", "PlannerConfig", "Positive",
    "RobotConfig", "VdaIdentity", "default_fleet", "load_fleet_config",
]
