"""A driver for the pure core: feeds events, runs planning inline, keeps what it published."""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field

from dispatcher.core import (
    Command,
    DispatcherCore,
    Event,
    OrderSubmitted,
    Persist,
    PlanFailed,
    PlanReady,
    PublishFleetStatus,
    PublishPlan,
    PublishStatus,
    Reply,
    RobotAppeared,
    RobotEventReceived,
    RobotStateReceived,
    StartPlanning,
    Tick,
)
from dispatcher.journal import Journal, Snapshot
from dispatcher.scheduler import solve
from dispatcher.service import robot_parks, robot_starts
from planner.maps import load_map
from planner.roadmap import Roadmap, build_roadmap
from schemas.config import AcoConfig, FleetConfig, default_fleet
from schemas.fleet import FleetClock, FleetStatus
from schemas.orders import Order, OrderAccepted, OrderRejected, OrderStatus, TaskSpec, TimeWindow
from schemas.robot import EventKind, Plan, Pose2D, RobotEvent, RobotMode, RobotState


@functools.lru_cache(maxsize=4)
def warehouse_roadmap(n_robots: int = 4) -> Roadmap:
    cfg = default_fleet(n_robots)
    return build_roadmap(load_map(cfg.map), cfg.robots[0].footprint, cfg.roadmap)


def fast_fleet(n_robots: int = 4, **dispatcher: object) -> FleetConfig:
    """The default fleet with a planner cut short, so unit tests plan in ~0.1 s."""
    cfg = default_fleet(n_robots)
    planner = cfg.planner.model_copy(update={"aco": AcoConfig(time_limit_s=0.05,
                                                               no_improvement=10)})
    disp = cfg.dispatcher.model_copy(update=dispatcher)
    return cfg.model_copy(update={"planner": planner, "dispatcher": disp})


def order(oid: str, *tasks: tuple[str, float, float], service: float = 1.0,
          absolute: bool = False) -> Order:
    return Order(order_id=oid, absolute_time=absolute, tasks=[
        TaskSpec(task_id=f"t{i}", station=s, window=TimeWindow(earliest=e, latest=lt),
                 service_time=service) for i, (s, e, lt) in enumerate(tasks)])


@dataclass
class Harness:
    core: DispatcherCore
    journal: Journal | None = None
    now: float = 0.0
    replies: dict[int, Reply] = field(default_factory=dict)
    statuses: list[OrderStatus] = field(default_factory=list)
    plans: list[Plan] = field(default_factory=list)
    fleet: list[FleetStatus] = field(default_factory=list)
    inline_planning: bool = True
    pending: list[StartPlanning] = field(default_factory=list)
    _q: int = 0

    @classmethod
    def make(cls, cfg: FleetConfig | None = None, journal: Journal | None = None,
             snapshot: Snapshot | None = None, now: float = 0.0) -> Harness:
        cfg = cfg or fast_fleet(4)
        rm = warehouse_roadmap(len(cfg.robots))
        # As the service wires it: with a journal, the journal is the archive.
        core = DispatcherCore(cfg, FleetClock(epoch=1e9, speed=cfg.speed), rm,
                              robot_starts(cfg, rm), snapshot, archive=journal,
                              parks=robot_parks(cfg, rm))
        return cls(core, journal, now)

    def feed(self, ev: Event) -> list[Command]:
        cmds = self.core.handle(ev)
        for c in cmds:
            if isinstance(c, Persist) and self.journal is not None:
                self.journal.write(c.ops)
            elif isinstance(c, Reply):
                self.replies[c.query] = c
            elif isinstance(c, PublishStatus):
                self.statuses.append(c.status)
            elif isinstance(c, PublishPlan):
                self.plans.append(c.plan)
            elif isinstance(c, PublishFleetStatus):
                self.fleet.append(c.status)
            elif isinstance(c, StartPlanning):
                self.pending.append(c)
        if self.inline_planning:
            self.run_planning()
        return cmds

    def run_planning(self) -> None:
        while self.pending:
            req = self.pending.pop(0).request
            try:
                outcome = solve(req, self.core.roadmap)
            except Exception as exc:  # noqa: BLE001 - surfaced as PlanFailed like the shell
                self.feed(PlanFailed(self.now, repr(exc)))
                raise
            self.feed(PlanReady(self.now, outcome))

    def submit_raw(self, payload: bytes) -> Reply:
        self._q += 1
        self.feed(OrderSubmitted(self.now, self._q, payload))
        return self.replies[self._q]

    def submit(self, o: Order) -> OrderAccepted | OrderRejected:
        r = self.submit_raw(o.to_bytes())
        return OrderAccepted.from_bytes(r.payload) if r.ok else OrderRejected.from_bytes(r.payload)

    def tick(self, dt: float = 0.0) -> None:
        self.now += dt
        self.feed(Tick(self.now))

    def all_alive(self) -> None:
        for rid in self.core.robots:
            self.feed(RobotAppeared(self.now, rid))

    def state(self, rid: str, x: float, y: float, revision: int | None = None,
              index: int = 0, speed: float = 0.0, mode: RobotMode = RobotMode.IDLE) -> None:
        st = RobotState(stamp=self.now, robot_id=rid, pose=Pose2D(x=x, y=y), speed=speed,
                        plan_id=self.core.plan_id(rid) if revision is not None else None,
                        revision=revision,
                        waypoint_index=index, mode=mode)
        self.feed(RobotStateReceived(self.now, rid, st.to_bytes()))

    def event(self, rid: str, kind: EventKind, order_id: str | None = None,
              task_id: str | None = None, revision: int | None = None) -> None:
        e = RobotEvent(stamp=self.now, robot_id=rid, kind=kind, order_id=order_id,
                       task_id=task_id, revision=revision)
        self.feed(RobotEventReceived(self.now, rid, e.to_bytes()))

    def last_plan(self, rid: str) -> Plan:
        return [p for p in self.plans if p.robot_id == rid][-1]

    def last_status(self, oid: str) -> OrderStatus:
        return [s for s in self.statuses if s.order_id == oid][-1]

    def states_of(self, oid: str) -> Sequence[str]:
        out: list[str] = []
        for s in self.statuses:
            if s.order_id == oid and (not out or out[-1] != s.state.value):
                out.append(s.state.value)
        return out


def planned(*tasks: tuple[str, float, float], n_robots: int = 2) -> tuple[Harness, str, str]:
    """Live robots and order o1 planned: (harness, the robot holding its first task, another)."""
    h = Harness.make(fast_fleet(n_robots))
    h.all_alive()
    h.submit(order("o1", *(tasks or (("s01", 0, 300),))))
    h.tick(0.2)
    rid = h.last_status("o1").tasks[0].robot_id
    assert rid is not None
    return h, rid, next(r for r in h.core.robots if r != rid)
