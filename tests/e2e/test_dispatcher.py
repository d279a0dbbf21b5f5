"""The dispatcher as a real process with real agents over a real router.

Windows met, replanning on request and on a stalled robot, an operator's pause and
resume, an agent killed mid-task, a dispatcher SIGKILLed and restarted on its journal,
and garbage intake. The fleet runs at SPEED x real time so each scenario takes seconds.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from dispatcher.client import FleetClient, NoDispatcher, Refused
from fleetbus import open_session
from schemas.keys import FleetKeys
from schemas.orders import Order, OrderState, OrderStatus, RejectCode, TaskSpec, TimeWindow
from schemas.robot import EventKind, Plan, RobotEvent
from schemas.transport import SessionSettings
from tests.procs import REPO, START_WALL_S, spawn, stop, wait_for, write_fast_fleet

pytestmark = pytest.mark.e2e

REAP_S = 30.0  # wall s for a SIGKILLed process to be gone: a loaded machine took over 5
SPEED = 10.0
FLEET = "dispe2e"
KEYS = FleetKeys(FLEET)


def _config(tmp_path: Path, n_robots: int) -> Path:
    return write_fast_fleet(tmp_path, FLEET, n_robots, SPEED)


@dataclass
class Watch:
    """Test-side subscriber: order statuses, plans and robot events as they pass the router."""

    statuses: list[OrderStatus] = field(default_factory=list)
    plans: list[Plan] = field(default_factory=list)
    events: list[RobotEvent] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def attach(self, session: Any) -> list[Any]:
        def add(kind: type, box: list[Any]) -> Any:
            def cb(s: Any) -> None:
                msg = kind.from_bytes(s.payload.to_bytes())
                with self.lock:
                    box.append(msg)
            return cb

        return [session.declare_subscriber(KEYS.order_status("*"), add(OrderStatus, self.statuses)),
                session.declare_subscriber(KEYS.robot_plan("*"), add(Plan, self.plans)),
                session.declare_subscriber(KEYS.robot_events("*"), add(RobotEvent, self.events))]

    def last(self, order_id: str) -> OrderStatus | None:
        with self.lock:
            mine = [s for s in self.statuses if s.order_id == order_id]
        return mine[-1] if mine else None

    def final(self, order_ids: list[str]) -> bool:
        return all((s := self.last(o)) is not None and s.state.final for o in order_ids)

    def done_counts(self) -> Counter[tuple[str, str]]:
        """Services heard, by (order, task). An agent passing a task it finished before
        (a plan crossed its task_done) reports it done again with reason "already done"
        and does not serve it: not a second service (as `benchmarks.chaos` counts)."""
        with self.lock:
            return Counter((e.order_id or "", e.task_id or "") for e in self.events
                           if e.kind == EventKind.TASK_DONE and e.reason != "already done")

    def revisions(self, robot_id: str) -> list[int]:
        with self.lock:
            return [p.revision for p in self.plans if p.robot_id == robot_id]


@dataclass
class Fleet:
    router: str
    config: Path
    tmp: Path
    epoch: float
    journal: Path
    client: FleetClient
    watch: Watch
    agents: dict[str, subprocess.Popen[bytes]] = field(default_factory=dict)
    dispatcher: subprocess.Popen[bytes] | None = None
    starts: int = 0

    def start_dispatcher(self) -> None:
        self.starts += 1
        self.dispatcher = spawn(
            ["dispatcher", "--config", str(self.config), "--connect", self.router,
             "--journal", str(self.journal), "--epoch", repr(self.epoch)],
            self.tmp / f"dispatcher-{self.starts}.log")

    def start_agent(self, rid: str, *extra: str) -> None:
        self.agents[rid] = spawn(
            ["agent", "--id", rid, "--config", str(self.config), "--connect", self.router,
             "--epoch", repr(self.epoch), *extra], self.tmp / f"agent-{rid}.log")

    def wait_alive(self, robots: list[str], timeout: float = START_WALL_S) -> None:
        def all_alive() -> bool:
            try:
                fs = self.client.fleet_status(timeout=3.0)
            except NoDispatcher:
                return False  # still starting
            return {r.robot_id for r in fs.robots if r.alive} >= set(robots)
        wait_for(all_alive, timeout, f"dispatcher to see robots {robots} alive", period=0.2)

    def submit(self, order: Order) -> None:
        self.client.submit(order)

    def wait_final(self, order_ids: list[str], timeout: float) -> list[OrderStatus]:
        wait_for(lambda: self.watch.final(order_ids), timeout, f"orders {order_ids} final")
        out = [self.watch.last(o) for o in order_ids]
        assert all(s is not None for s in out)
        return out  # type: ignore[return-value]

    def log(self) -> str:
        return "\n".join(p.read_text(errors="replace")[-3000:]
                         for p in sorted(self.tmp.glob("*.log")))


@contextmanager
def fleet(tmp_path: Path, router: str, n_robots: int, agent_faults: dict[str, str] | None = None,
          late: tuple[str, ...] = ()) -> Iterator[Fleet]:
    """Router given; dispatcher and one agent per robot (except `late` ones) started here."""
    cfg = _config(tmp_path, n_robots)
    with open_session(SessionSettings(connect=(router,))) as session:
        watch = Watch()
        subs = watch.attach(session)
        client = FleetClient(SessionSettings(connect=(router,)), fleet=FLEET, timeout=20.0)
        f = Fleet(router, cfg, tmp_path, time.time(), tmp_path / "journal.db", client, watch)
        try:
            f.start_dispatcher()
            for i in range(n_robots):
                rid = f"r{i + 1}"
                if rid in late:
                    continue
                faults = (agent_faults or {}).get(rid)
                f.start_agent(rid, *(("--faults", faults) if faults else ()))
            f.wait_alive([f"r{i + 1}" for i in range(n_robots) if f"r{i + 1}" not in late])
            yield f
        except BaseException:
            print(f.log())
            raise
        finally:
            for p in f.agents.values():
                stop(p)
            if f.dispatcher is not None:
                stop(f.dispatcher)
            client.close()
            for s in subs:
                s.undeclare()


def _order(oid: str, *tasks: tuple[str, float, float], service: float = 2.0) -> Order:
    return Order(order_id=oid, tasks=[
        TaskSpec(task_id=f"t{i}", station=s, window=TimeWindow(earliest=e, latest=lt),
                 service_time=service) for i, (s, e, lt) in enumerate(tasks)])


def test_orders_are_completed_inside_their_windows(tmp_path: Path, router: str) -> None:
    """Orders with windows spread over three robots are all completed inside their windows."""
    with fleet(tmp_path, router, 3) as f:
        orders = [_order("a", ("s01", 0, 60), ("s06", 10, 90)),
                  _order("b", ("s11", 0, 60), ("s16", 20, 120)),
                  _order("c", ("s03", 5, 70), ("s13", 0, 100))]
        for o in orders:
            f.submit(o)
        final = f.wait_final([o.order_id for o in orders], timeout=40)
        for st in final:
            assert st.state == OrderState.COMPLETED, st
            for t in st.tasks:
                assert t.arrived_at is not None and t.done_at is not None
                assert t.arrived_at <= t.window.latest + 0.25, t
                assert t.done_at >= t.window.earliest, t
        assert max(f.watch.done_counts().values()) == 1


PAUSE_HOLD_S = 8.0  # fleet s the paused robot must stand (twice behind_threshold_s)


def _pause_stands_then_completes(f: Fleet, router: str) -> None:
    """An operator pauses the robot driving to order p's station: the agent brakes
    and stands (mode waiting, `paused`) for PAUSE_HOLD_S fleet s, and the dispatcher,
    seeing it fall behind, sends it a new revision while it stands; junk on its pause key
    gets an error naming the field; `antfleet resume ROBOT` (the CLI), and p completes,
    its task done once. A robot that does not exist is named in the error."""
    from dispatcher.client import NoRobot
    from schemas.robot import RobotMode, RobotState

    states: dict[str, list[RobotState]] = {}
    lock = threading.Lock()

    def on_state(sample: Any) -> None:
        st = RobotState.from_bytes(sample.payload.to_bytes())
        with lock:
            states.setdefault(st.robot_id, []).append(st)

    def driver() -> str | None:
        with f.watch.lock:
            return next((p.robot_id for p in reversed(f.watch.plans)
                         if any(t.order_id == "p" for t in p.tasks)), None)

    with open_session(SessionSettings(connect=(router,))) as s:
        sub = s.declare_subscriber(KEYS.robot_state("*"), on_state)
        f.submit(_order("p", ("s02", 0, 600), service=1.0))  # ~7 m from dock1
        wait_for(lambda: driver() is not None, 30, "order p planned")
        rid = driver() or ""
        wait_for(lambda: bool(states.get(rid)) and states[rid][-1].speed > 0.3, 30,
                 f"{rid} driving to p")
        rev = f.watch.revisions(rid)[-1]
        reply = f.client.pause(rid)
        assert reply.robot_id == rid and reply.paused, reply

        def standing() -> list[RobotState]:
            with lock:
                held = [st for st in states[rid] if st.paused and st.speed == 0.0]
            return held if len({(st.pose.x, st.pose.y) for st in held}) == 1 else []

        wait_for(lambda: len(held := standing()) > 1 and
                 held[-1].stamp - held[0].stamp >= PAUSE_HOLD_S, 30,
                 f"{rid} paused and standing")
        wait_for(lambda: f.watch.revisions(rid)[-1] > rev, 30, f"a new plan for paused {rid}")
        held = standing()
        assert held and {st.mode for st in held} == {RobotMode.WAITING}
        assert (p := f.watch.last("p")) is not None and not p.state.final, p  # paused mid-way
        assert not any(k[0] == "p" for k in f.watch.done_counts())
        # Junk on the pause key: an error reply naming the field; the robot stays paused.
        errs = [r.err.payload.to_bytes().decode() for r in s.get(
            KEYS.robot_pause(rid), payload=b'{"paused": "yes"}', timeout=10.0) if r.err]
        assert len(errs) == 1 and f"robot {rid!r}: bad pause request" in errs[0] \
            and "paused" in errs[0].split("request", 1)[1], errs
        assert f.client.pause(rid).paused
        with pytest.raises(NoRobot, match="'r9'"):
            with FleetClient(SessionSettings(connect=(router,)), fleet=FLEET,
                             timeout=0.5) as short:
                short.pause("r9")
        cli = subprocess.run(
            [sys.executable, "-m", "antfleet", "resume", rid, "--connect", router, "--fleet",
             FLEET, "--timeout", "10"], capture_output=True, text=True, timeout=60, cwd=REPO)
        assert cli.returncode == 0 and cli.stdout.strip() == f"{rid}: running", cli
        (st,) = f.wait_final(["p"], timeout=60)
        sub.undeclare()
    assert st.state == OrderState.COMPLETED, st
    assert f.watch.done_counts()[("p", "t0")] == 1, f.watch.done_counts()
    with lock:
        assert not states[rid][-1].paused


def test_replan_request_and_a_stalled_robot_get_new_revisions(tmp_path: Path,
                                                               router: str) -> None:
    """A replan request, and a robot stalled behind its plan, each lead to a new revision."""
    # Both agents stall for 30 fleet s out of every 40 from t=40 (about when plans start
    # on an idle machine) to t=560; whichever robot drives the order falls behind its
    # plan. The 10 s between stalls is shorter than the order's driving (~25 s), so an
    # order that starts late still meets one: with one stall (40-120), and then with
    # 80 s gaps, a loaded machine brought the order in after a stall and it was done
    # before the next.
    spec = ",".join(f"stall={40 + 40 * k}:30" for k in range(13))
    stall = {"r1": spec, "r2": spec}
    with fleet(tmp_path, router, 2, agent_faults=stall) as f:
        f.submit(_order("a", ("s02", 0, 400), ("s04", 0, 400)))

        def busy() -> str | None:
            with f.watch.lock:
                return next((p.robot_id for p in f.watch.plans if p.tasks), None)
        wait_for(lambda: busy() is not None, 60, "a plan with tasks")
        rid = busy()
        assert rid is not None
        rev = f.watch.revisions(rid)[-1]
        # The agent's own voice on its events key, as its blocked-replan rule would send it.
        with open_session(SessionSettings(connect=(router,))) as s:
            s.put(KEYS.robot_events(rid), RobotEvent(
                robot_id=rid, kind=EventKind.REPLAN_REQUESTED, plan_id=rid, revision=rev,
                reason="test").to_bytes())
            wait_for(lambda: f.watch.revisions(rid)[-1] > rev, 10, f"a new plan for {rid}")
        # Both robots stall, and the planner may move the order to the other one while
        # they do: any new revision is a plan for a stalled robot.
        def newest() -> int:
            return max(f.watch.revisions(r)[-1] if f.watch.revisions(r) else -1
                       for r in ("r1", "r2"))
        rev = newest()
        wait_for(lambda: newest() > rev, 30, "a new plan for a stalled robot")
        f.wait_final(["a"], timeout=90)  # driving 1 fleet s in 4: ~15 wall s when idle


def test_killed_agent_has_its_tasks_finished_by_another(tmp_path: Path, router: str) -> None:
    """SIGKILL an agent between two of its tasks: another robot serves the rest.

    r1 runs alone, so it holds every task; when it has done its first, it is killed
    and r2 comes up. (A kill during a service is the next test.) Before, while r1 is
    alone, it is paused and resumed on an order of its own (`_pause_stands_then_completes`:
    this fleet's start-up serves both).
    """
    with fleet(tmp_path, router, 2, late=("r2",)) as f:
        _pause_stands_then_completes(f, router)
        f.submit(_order("a", ("s01", 0, 600), ("s05", 0, 600), ("s09", 0, 600)))

        def first_done() -> RobotEvent | None:
            with f.watch.lock:
                return next((e for e in f.watch.events if e.kind == EventKind.TASK_DONE
                             and e.order_id == "a"), None)
        wait_for(lambda: first_done() is not None, 30, "r1 to finish its first task")
        ev = first_done()
        assert ev is not None and ev.robot_id == "r1"
        f.agents["r1"].send_signal(signal.SIGKILL)
        f.agents["r1"].wait(REAP_S)
        f.start_agent("r2")
        (st,) = f.wait_final(["a"], timeout=60)
        assert st.state in (OrderState.COMPLETED, OrderState.LATE), st
        by = {t.task_id: t.robot_id for t in st.tasks}
        assert by[ev.task_id] == "r1"
        assert sorted(r for t, r in by.items() if t != ev.task_id) == ["r2", "r2"], by
        assert max(f.watch.done_counts().values()) == 1


def test_agent_killed_during_service_has_the_task_served_by_another(tmp_path: Path,
                                                                    router: str) -> None:
    """SIGKILL the agent while it serves on the station: the other robot takes the task over."""
    with fleet(tmp_path, router, 2) as f:
        f.submit(_order("m", ("s05", 0, 900), service=40.0))

        def started() -> RobotEvent | None:
            with f.watch.lock:
                return next((e for e in f.watch.events if e.kind == EventKind.TASK_STARTED),
                            None)
        wait_for(lambda: started() is not None, 40, "a robot to start serving")
        ev = started()
        assert ev is not None and ev.robot_id is not None
        victim = ev.robot_id
        f.agents[victim].send_signal(signal.SIGKILL)
        f.agents[victim].wait(REAP_S)
        (st,) = f.wait_final(["m"], timeout=60)
        assert st.state in (OrderState.COMPLETED, OrderState.LATE), st
        (task,) = st.tasks
        assert task.robot_id is not None and task.robot_id != victim, st
        assert max(f.watch.done_counts().values()) == 1


def test_dispatcher_sigkill_restart_finishes_every_order_once(tmp_path: Path,
                                                               router: str) -> None:
    """Kill -9 the dispatcher mid-run, restart it on its journal: every order done, once."""
    with fleet(tmp_path, router, 2) as f:
        orders = [_order(f"o{i}", (st, 0, 400)) for i, st in
                  enumerate(["s01", "s16", "s05", "s12", "s09"])]
        for o in orders[:3]:
            f.submit(o)
        wait_for(lambda: sum(f.watch.done_counts().values()) >= 1, 40, "a first task done")
        for o in orders[3:]:
            f.submit(o)
        assert f.dispatcher is not None
        f.dispatcher.send_signal(signal.SIGKILL)
        f.dispatcher.wait(REAP_S)
        time.sleep(0.5)
        f.start_dispatcher()
        final = f.wait_final([o.order_id for o in orders], timeout=60)
        assert all(s.state == OrderState.COMPLETED for s in final), final
        counts = f.watch.done_counts()
        assert {k: v for k, v in counts.items() if v != 1} == {}
        assert set(counts) == {(o.order_id, "t0") for o in orders}
        with f.watch.lock:
            plans = list(f.watch.plans)
        # The restarted dispatcher republishes the current plans as they were, then goes on
        # with higher revisions: a revision never names two different plans.
        by_rev: dict[int, Plan] = {}
        for p in plans:
            assert by_rev.setdefault(p.revision, p) == p
        firsts = list(dict.fromkeys(p.revision for p in plans))
        assert firsts == sorted(firsts)


def test_malformed_submissions_get_errors_then_a_good_order_is_accepted(
        tmp_path: Path, router: str) -> None:
    """200 malformed submissions each get an error reply; then a good order is accepted."""
    with fleet(tmp_path, router, 1) as f:
        bad = [b"", b"{", b"\xff\xfe", b"[]", b'{"order_id": 1}', b'{"order_id": "a b"}',
               json.dumps({"order_id": "x", "tasks": [{"task_id": "t", "station": "s01",
                                                       "window": {"earliest": "no"}}]}).encode(),
               b"{" + b"[" * 5000, b"{}" * 200_000]
        codes: Counter[str] = Counter()
        for i in range(200):
            with pytest.raises(Refused) as exc:
                f.client.submit_raw(bad[i % len(bad)])
            codes[exc.value.rejection.code.value] += 1
        assert sum(codes.values()) == 200
        assert set(codes) <= {RejectCode.MALFORMED.value, RejectCode.TOO_LARGE.value}
        acc = f.client.submit(_order("good", ("s01", 0, 300)))
        assert acc.order_id == "good" and not acc.duplicate
        f.wait_final(["good"], timeout=30)
