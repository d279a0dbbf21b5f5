"""Fleet-wide status and the map as published on the bus."""

from __future__ import annotations

import time
from typing import Annotated, ClassVar

from pydantic import Field

from schemas.common import Finite, FleetSeconds, Id, Message, Positive, StrictModel
from schemas.orders import MAX_TASKS_PER_ORDER, OrderState
from schemas.robot import RobotMode


class FleetClock(StrictModel):
    """Fleet time = (unix time - epoch) * speed."""

    epoch: Annotated[float, Field(gt=0, allow_inf_nan=False)]
    speed: Positive

    def now(self) -> float:
        """Current fleet time in fleet seconds."""
        return (time.time() - self.epoch) * self.speed

    def wall_delay(self, fleet_seconds: float) -> float:
        """Wall-clock seconds that `fleet_seconds` of fleet time take."""
        return fleet_seconds / self.speed

    def to_unix(self, fleet_t: float) -> float:
        return self.epoch + fleet_t / self.speed


class RobotSummary(StrictModel):
    robot_id: Id
    alive: bool
    mode: RobotMode | None = None
    task_id: Id | None = None
    revision: int | None = None


MAX_LISTED_ORDERS = 100


class OpenOrder(StrictModel):
    """One open order as `antfleet status` lists it (absolute fleet times)."""

    order_id: Id
    state: OrderState
    robots: Annotated[list[Id], Field(max_length=MAX_TASKS_PER_ORDER)] = []
    eta: FleetSeconds | None = None  # when its last planned task is reached
    due: FleetSeconds  # the earliest `latest` among its open tasks
    accepted_at: FleetSeconds


class FleetStatus(Message):
    """Published on `fleet/status` at 1 Hz by the dispatcher."""

    fleet: Id
    clock: FleetClock
    robots: Annotated[list[RobotSummary], Field(max_length=1000)] = []
    orders_by_state: dict[str, int] = {}
    # The open orders that are due first (at most MAX_LISTED_ORDERS of them).
    open_orders: Annotated[list[OpenOrder], Field(max_length=MAX_LISTED_ORDERS)] = []
    # Traffic deadlocks since the dispatcher started: broken by a robot backing off, and
    # those where no robot of it had anywhere to go.
    deadlocks_resolved: Annotated[int, Field(ge=0)] = 0
    deadlocks_unresolved: Annotated[int, Field(ge=0)] = 0


class Station(StrictModel):
    name: Id
    x: Finite
    y: Finite
    node: int


class MapMessage(Message):
    """The occupancy grid and roadmap the fleet uses, on the `map` key.

    `occupancy_rle` run-length encodes the row-major grid (row 0 at `origin_y`),
    starting with a run of free cells; runs alternate free/occupied.
    """

    max_payload_bytes: ClassVar[int] = 8 * 1024 * 1024

    name: Annotated[str, Field(max_length=256)]
    resolution: Positive
    width: Annotated[int, Field(gt=0, le=10000)]
    height: Annotated[int, Field(gt=0, le=10000)]
    origin_x: Finite = 0.0
    origin_y: Finite = 0.0
    occupancy_rle: Annotated[list[int], Field(max_length=2_000_000)]
    stations: Annotated[list[Station], Field(max_length=10000)] = []
    nodes: Annotated[list[tuple[float, float]], Field(max_length=200_000)] = []
    edges: Annotated[list[tuple[int, int]], Field(max_length=1_000_000)] = []


__all__ = ["MAX_LISTED_ORDERS", "FleetClock", "FleetStatus", "MapMessage", "OpenOrder",
           "RobotSummary", "Station"]
