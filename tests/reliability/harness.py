"""A fleet of real processes for fault tests: router, dispatcher, agents, recorder, a watcher.

Unlike the shared `router` fixture the router here is owned by the fleet, so a
test can kill it and start a new one on the same port. The watcher is the
test's own session: it notes, with the monotonic time it saw them, every order
status, plan, robot event and liveliness change, so delays are measured as a
bystander on the bus sees them.
"""

from __future__ import annotations

import subprocess
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dispatcher.client import FleetClient, NoDispatcher
from fleetbus import open_session
from schemas.common import Message
from schemas.config import FleetConfig
from schemas.keys import FleetKeys, parse_key
from schemas.orders import Order, OrderStatus, TaskSpec, TimeWindow
from schemas.robot import EventKind, Plan, RobotEvent, RobotState
from schemas.transport import SessionSettings
from tests.procs import (
    START_WALL_S,
    endpoint,
    free_port,
    spawn,
    stop,
    wait_for,
    wait_port,
    write_fast_fleet,
)

FLEET = "faults"
KEYS = FleetKeys(FLEET)
def write_config(tmp: Path, n_robots: int, speed: float,
                 config: FleetConfig | None = None) -> Path:
    """The fleet file: the fast fleet at the docks, or `config` as given."""
    if config is None:
        return write_fast_fleet(tmp, FLEET, n_robots, speed)
    path = tmp / "fleet.json"
    path.write_text(config.model_dump_json())
    return path


def order(oid: str, *stations: str, service: float = 2.0, latest: float = 600.0) -> Order:
    """An order with one task per station; task ids are unique across orders (`<oid>-<k>`)."""
    return Order(order_id=oid, tasks=[
        TaskSpec(task_id=f"{oid}-{k}", station=s, window=TimeWindow(earliest=0, latest=latest),
                 service_time=service) for k, s in enumerate(stations)])


@dataclass
class Watch:
    """Everything the test's own session saw, stamped with time.monotonic()."""

    statuses: list[OrderStatus] = field(default_factory=list)
    plans: list[tuple[float, Plan]] = field(default_factory=list)
    events: list[tuple[float, RobotEvent]] = field(default_factory=list)
    states: dict[str, tuple[float, RobotState]] = field(default_factory=dict)
    alive: list[tuple[float, str, bool]] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def attach(self, session: Any) -> list[Any]:
        import zenoh

        def add(kind: type[Message], box: list[Any], stamped: bool = True) -> Any:
            def cb(s: Any) -> None:
                msg = kind.from_bytes(s.payload.to_bytes())
                with self.lock:
                    box.append((time.monotonic(), msg) if stamped else msg)
            return cb

        def on_state(s: Any) -> None:
            st = RobotState.from_bytes(s.payload.to_bytes())
            with self.lock:
                self.states[st.robot_id] = (time.monotonic(), st)

        def on_token(s: Any) -> None:
            parsed = parse_key(str(s.key_expr))
            who = parsed.entity if parsed is not None and parsed.entity else "dispatcher"
            with self.lock:
                self.alive.append((time.monotonic(), who, s.kind == zenoh.SampleKind.PUT))

        return [
            session.declare_subscriber(KEYS.order_status("*"),
                                       add(OrderStatus, self.statuses, stamped=False)),
            session.declare_subscriber(KEYS.robot_plan("*"), add(Plan, self.plans)),
            session.declare_subscriber(KEYS.robot_events("*"), add(RobotEvent, self.events)),
            session.declare_subscriber(KEYS.robot_state("*"), on_state),
            session.liveliness().declare_subscriber(KEYS.liveliness_all(), on_token,
                                                    history=True),
        ]

    def last(self, order_id: str) -> OrderStatus | None:
        with self.lock:
            mine = [s for s in self.statuses if s.order_id == order_id]
        return mine[-1] if mine else None

    def final(self, order_ids: list[str]) -> bool:
        return all((s := self.last(o)) is not None and s.state.final for o in order_ids)

    def live(self) -> set[str]:
        """Who holds a token now, by the last change seen for each."""
        now: dict[str, bool] = {}
        with self.lock:
            for _, who, up in self.alive:
                now[who] = up
        return {w for w, up in now.items() if up}

    def drop_time(self, who: str, after: float = 0.0) -> float | None:
        with self.lock:
            return next((t for t, w, up in self.alive if w == who and not up and t >= after),
                        None)

    def events_of(self, kind: EventKind) -> list[tuple[float, RobotEvent]]:
        with self.lock:
            return [(t, e) for t, e in self.events if e.kind == kind]

    def plans_after(self, t0: float) -> list[tuple[float, Plan]]:
        with self.lock:
            return [(t, p) for t, p in self.plans if t >= t0]

    def current_plan(self, robot_id: str) -> Plan | None:
        with self.lock:
            mine = [p for _, p in self.plans if p.robot_id == robot_id]
        return max(mine, key=lambda p: p.revision) if mine else None


@dataclass
class Fleet:
    tmp: Path
    port: int
    config: Path
    epoch: float
    speed: float
    watch: Watch
    client: FleetClient
    router: subprocess.Popen[bytes] | None = None
    dispatcher: subprocess.Popen[bytes] | None = None
    recorder: subprocess.Popen[bytes] | None = None
    agents: dict[str, subprocess.Popen[bytes]] = field(default_factory=dict)
    routers: int = 0

    @property
    def endpoint(self) -> str:
        return endpoint(self.port)

    def start_router(self) -> None:
        self.routers += 1
        self.router = spawn(["router", "--listen", self.endpoint],
                            self.tmp / f"router-{self.routers}.log")
        wait_port(self.port)

    def _clock(self) -> list[str]:
        return ["--epoch", repr(self.epoch), "--speed", repr(self.speed)]

    def start_dispatcher(self) -> None:
        self.dispatcher = spawn(["dispatcher", "--config", str(self.config), "--connect",
                                 self.endpoint, "--journal", str(self.tmp / "journal.db"),
                                 *self._clock()], self.tmp / "dispatcher.log")

    def start_agent(self, rid: str) -> None:
        self.agents[rid] = spawn(["agent", "--id", rid, "--config", str(self.config),
                                  "--connect", self.endpoint, *self._clock()],
                                 self.tmp / f"agent-{rid}.log")

    def start_recorder(self, out: Path, flush: float = 0.2) -> None:
        log = self.tmp / "recorder.log"
        self.recorder = spawn(["record", "--out", str(out), "--connect", self.endpoint,
                               "--config", str(self.config), "--flush", repr(flush),
                               *self._clock()], log)
        wait_for(lambda: "recording antfleet/" in log.read_text(errors="replace"), 20,
                 "the recorder to subscribe")

    def wait_alive(self, robots: list[str], timeout: float = START_WALL_S) -> None:
        def all_alive() -> bool:
            try:
                fs = self.client.fleet_status(timeout=3.0)
            except NoDispatcher:
                return False
            return {r.robot_id for r in fs.robots if r.alive} >= set(robots)
        wait_for(all_alive, timeout, f"dispatcher to see robots {robots} alive", period=0.2)

    def wait_final(self, order_ids: list[str], timeout: float) -> list[OrderStatus]:
        wait_for(lambda: self.watch.final(order_ids), timeout, f"orders {order_ids} final")
        return [s for o in order_ids if (s := self.watch.last(o)) is not None]

    def fleet_time(self, mono: float | None = None) -> float:
        """Fleet time now, or when the watcher's time.monotonic() read `mono`."""
        unix = time.time() if mono is None else mono + (time.time() - time.monotonic())
        return (unix - self.epoch) * self.speed

    def done_in_agent_logs(self) -> Counter[str]:
        """task_done lines of every agent's own log: what the robots did, bus or no bus
        ('already done' re-reports of a finished task are not services)."""
        from benchmarks.chaos import services_in_logs

        return services_in_logs(self.tmp)

    def log(self) -> str:
        return "\n".join(f"--- {p.name}\n" + p.read_text(errors="replace")[-2500:]
                         for p in sorted(self.tmp.glob("*.log")))


@contextmanager
def fleet(tmp: Path, n_robots: int, speed: float, config: FleetConfig | None = None,
          record: Path | None = None,
          before_dispatcher: Callable[[Fleet], None] | None = None) -> Iterator[Fleet]:
    """Router, dispatcher and one agent per robot, all alive; everything stopped on exit.

    `config` replaces the fast fleet at the docks (its fleet name must be FLEET);
    `record` starts a recorder into that file before the dispatcher; `before_dispatcher`
    is called then too (after the recorder), to start another bystander that must hear
    the fleet from its first message; what it starts is the caller's to stop."""
    port = free_port()
    cfg = write_config(tmp, n_robots, speed, config)
    f: Fleet | None = None
    subs: list[Any] = []
    procs: list[subprocess.Popen[bytes]] = []
    try:
        router = spawn(["router", "--listen", endpoint(port)], tmp / "router-0.log")
        procs.append(router)
        wait_port(port)
        with open_session(SessionSettings(connect=(endpoint(port),))) as session:
            watch = Watch()
            subs = watch.attach(session)
            client = FleetClient(SessionSettings(connect=(endpoint(port),)), fleet=FLEET,
                                 timeout=20.0)
            f = Fleet(tmp, port, cfg, time.time(), speed, watch, client, router=router)
            robots = [r.robot_id for r in config.robots] if config is not None \
                else [f"r{i + 1}" for i in range(n_robots)]
            try:
                if record is not None:
                    f.start_recorder(record)
                if before_dispatcher is not None:
                    before_dispatcher(f)
                f.start_dispatcher()
                for rid in robots:
                    f.start_agent(rid)
                f.wait_alive(robots)
                yield f
            except BaseException:
                print(f.log())
                raise
            finally:
                for p in [*f.agents.values(), f.recorder, f.dispatcher]:
                    if p is not None:
                        stop(p)
                client.close()
                for s in subs:
                    s.undeclare()
    finally:
        if f is not None and f.router is not None:
            procs.append(f.router)
        for p in procs:
            stop(p)
