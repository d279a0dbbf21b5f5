"""One valid message of every bus type, on its key, for record/read tests."""

from __future__ import annotations

from schemas.common import Message
from schemas.fleet import FleetClock, FleetStatus, MapMessage, RobotSummary, Station
from schemas.keys import FleetKeys
from schemas.orders import (
    CancelRequest,
    Order,
    OrderState,
    OrderStatus,
    TaskSpec,
    TaskState,
    TaskStatus,
    TimeWindow,
)
from schemas.robot import (
    Conflict,
    EventKind,
    PauseRequest,
    Plan,
    PlanTask,
    Pose2D,
    RobotEvent,
    RobotMode,
    RobotState,
    Waypoint,
)

FLEET = "testfleet"
KEYS = FleetKeys(FLEET)
W = TimeWindow(earliest=0.0, latest=30.0)


def small_map() -> MapMessage:
    """A 4 x 3 grid with one occupied cell in the middle row."""
    # Row-major 12 cells: 5 free, 1 occupied, 6 free.
    return MapMessage(stamp=0.5, name="tiny", resolution=0.5, width=4, height=3,
                      occupancy_rle=[5, 1, 6],
                      stations=[Station(name="s1", x=0.25, y=0.25, node=0)],
                      nodes=[(0.25, 0.25), (1.75, 1.25)], edges=[(0, 1)])


def every_message() -> list[tuple[str, Message]]:
    """(key, message) for every model in the registry."""
    order = Order(stamp=1.0, order_id="o1",
                  tasks=[TaskSpec(task_id="t1", station="s1", window=W, service_time=2.0)])
    status = OrderStatus(stamp=1.5, order_id="o1", state=OrderState.ACCEPTED, tasks=[
        TaskStatus(task_id="t1", station="s1", window=W, state=TaskState.PENDING)])
    plan = Plan(stamp=2.0, robot_id="r1", plan_id="p1", revision=0, waypoints=[
        Waypoint(x=0.0, y=0.0, theta=0.0, t=2.0), Waypoint(x=1.0, y=0.0, theta=0.0, t=4.0)],
        tasks=[PlanTask(task_id="t1", order_id="o1", waypoint_index=1, window=W)])
    state = RobotState(stamp=2.5, robot_id="r1", pose=Pose2D(x=0.5, y=0.0, theta=0.1),
                       speed=0.4, plan_id="p1", revision=0, waypoint_index=1,
                       mode=RobotMode.MOVING)
    event = RobotEvent(stamp=3.0, robot_id="r1", kind=EventKind.CONFLICT_DETECTED,
                       conflict=Conflict(robots=["r1", "r2"], x=1.0, y=2.0, t=3.5))
    fleet = FleetStatus(stamp=3.5, fleet=FLEET, clock=FleetClock(epoch=1.7e9, speed=10.0),
                        robots=[RobotSummary(robot_id="r1", alive=True)],
                        orders_by_state={"accepted": 1})
    return [
        (KEYS.orders_submit(), order),
        (KEYS.orders_cancel(), CancelRequest(stamp=1.2, order_id="o1")),
        (KEYS.order_status("o1"), status),
        (KEYS.robot_plan("r1"), plan),
        (KEYS.robot_state("r1"), state),
        (KEYS.robot_events("r1"), event),
        (KEYS.fleet_status(), fleet),
        (KEYS.map(), small_map()),
        (KEYS.robot_pause("r1"), PauseRequest(stamp=3.2, paused=True)),
    ]
