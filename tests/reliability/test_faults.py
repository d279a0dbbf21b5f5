"""Faults survived by a running fleet of real processes over a real router on loopback.

Each test says what it lost. The dispatcher SIGKILL + journal restart case
lives in tests/e2e/test_dispatcher.py; here: agents killed and frozen (their
tasks move to another robot within REASSIGN_FLEET_S of fleet time), the router
killed and replaced, and the recorder killed mid-run.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

from antfleet.cli import main
from fleetlog.reader import RunReader
from schemas.orders import OrderState, OrderStatus
from schemas.robot import EventKind, Plan, RobotState
from tests.procs import stop, wait_for
from tests.reliability.harness import Fleet, fleet, order

pytestmark = pytest.mark.e2e

SPEED = 10.0
REASSIGN_FLEET_S = 3.0


def _done(f: Fleet) -> set[str]:
    return {e.task_id or "" for _, e in f.watch.events_of(EventKind.TASK_DONE)}


def _victim(f: Fleet, exclude: set[str], timeout: float) -> tuple[str, list[str]]:
    """Wait for a robot (not in `exclude`) to finish a task while its plan holds more.

    Faults strike right after a task_done: the robot then stands at a station, not
    in an aisle that the others need (agents hold a silent peer static where it
    was last seen, so a robot dead in an aisle blocks it for good).
    """
    seen = 0
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        evs = f.watch.events_of(EventKind.TASK_DONE)
        for _, ev in evs[seen:]:
            if ev.robot_id in exclude:
                continue
            plan = f.watch.current_plan(ev.robot_id)
            left = [t.task_id for t in (plan.tasks if plan else []) if t.task_id not in _done(f)]
            if left:
                return ev.robot_id, left
        seen = len(evs)
        time.sleep(0.01)
    raise AssertionError(f"no robot outside {exclude} finished a task with more to do")


def _reassigned_within(f: Fleet, victim: str, tasks: list[str], t_drop: float) -> float:
    """Fleet seconds from the victim's token drop until other robots' plans carry all `tasks`."""
    def carried() -> dict[str, float]:
        out: dict[str, float] = {}
        for t, p in f.watch.plans_after(t_drop):
            if p.robot_id == victim:
                continue
            for pt in p.tasks:
                out.setdefault(pt.task_id, t)
        return out

    wait_for(lambda: set(tasks) <= set(carried()), 10, f"{victim}'s tasks {tasks} to move")
    got = carried()
    return f.fleet_seconds(max(got[t] for t in tasks) - t_drop)


def test_killed_and_frozen_agents_tasks_move_within_3s(tmp_path: Path) -> None:
    """SIGKILL one agent, SIGSTOP another: their open tasks reach the third robot's plans
    within 3 fleet s of each token drop, and every task is done exactly once. Lost: nothing."""
    stations = ["s01", "s04", "s06", "s09", "s11", "s14", "s16", "s03", "s13"]
    with fleet(tmp_path, 3, SPEED) as f:
        orders = [order(f"o{i}", *stations[3 * i: 3 * i + 3]) for i in range(3)]
        for o in orders:
            f.client.submit(o)

        killed, k_tasks = _victim(f, set(), timeout=40)
        t_kill = time.monotonic()
        f.agents[killed].send_signal(signal.SIGKILL)
        f.agents[killed].wait(5)
        wait_for(lambda: f.watch.drop_time(killed, t_kill) is not None, 5,
                 f"{killed}'s token to drop")
        t_drop = f.watch.drop_time(killed, t_kill)
        assert t_drop is not None
        kill_delay = _reassigned_within(f, killed, k_tasks, t_drop)

        frozen, z_tasks = _victim(f, {killed}, timeout=40)
        t_freeze = time.monotonic()
        os.kill(f.agents[frozen].pid, signal.SIGSTOP)
        wait_for(lambda: f.watch.drop_time(frozen, t_freeze) is not None, 10,
                 f"the frozen {frozen}'s token to drop (lease)")
        t_drop = f.watch.drop_time(frozen, t_freeze)
        assert t_drop is not None
        lease = t_drop - t_freeze
        freeze_delay = _reassigned_within(f, frozen, z_tasks, t_drop)

        final = f.wait_final([o.order_id for o in orders], timeout=60)
        f.agents[frozen].send_signal(signal.SIGKILL)
        f.agents[frozen].wait(5)
        print(f"killed {killed}: {k_tasks} moved {kill_delay:.2f} fleet s after its token "
              f"dropped; frozen {frozen}: token dropped {lease:.2f} s wall after SIGSTOP, "
              f"{z_tasks} moved {freeze_delay:.2f} fleet s later")
        assert kill_delay <= REASSIGN_FLEET_S, kill_delay
        assert freeze_delay <= REASSIGN_FLEET_S, freeze_delay
        assert [s.state for s in final] == [OrderState.COMPLETED] * 3, final
        all_tasks = {t.task_id for o in orders for t in o.tasks}
        assert f.done_in_agent_logs() == {t: 1 for t in all_tasks}
        by = {t.task_id: t.robot_id for s in final for t in s.tasks}
        assert not {by[t] for t in k_tasks} & {killed}
        assert not {by[t] for t in z_tasks} & {frozen}


def _recorded_since(run: Path, fleet_t: float) -> bool:
    """The recorder's file, read as it is being written, holds a state stamped after `fleet_t`."""
    with RunReader(run) as r:
        return any(m.stamp > fleet_t for _, m in r.messages("robots/*/state", model=RobotState))


def test_router_restart_everyone_reconnects_and_killed_recorder_recovers(
        tmp_path: Path) -> None:
    """Kill the router mid-run and start a new one on its port: dispatcher, agents, recorder
    and clients reconnect (tokens drop and come back), orders submitted before and after all
    complete, each task done exactly once. Then SIGKILL the recorder: `antfleet log recover`
    gives a whole file holding every plan the watcher saw since the reconnection and every
    order's final status. Lost: the bus traffic of the outage itself (nobody can receive it),
    and at most the recorder's last flush period (0.2 s) before its kill; no order, no task."""
    run = tmp_path / "run.mcap"
    with fleet(tmp_path, 2, SPEED) as f:
        f.start_recorder(run)
        before = [order("a", "s01", "s06"), order("b", "s11", "s16")]
        for o in before:
            f.client.submit(o)
        wait_for(lambda: bool(_done(f)), 40, "a first task done")

        assert f.router is not None
        f.router.send_signal(signal.SIGKILL)
        f.router.wait(5)
        t_down = time.monotonic()
        wait_for(lambda: not f.watch.live(), 5, "every token to drop with the router")
        time.sleep(0.5)
        f.start_router()
        t_up = time.monotonic()
        everyone = {"r1", "r2", "dispatcher"}
        wait_for(lambda: everyone <= f.watch.live(), 30, f"tokens of {everyone} back")
        t_back = time.monotonic()
        fleet_back = (time.time() - f.epoch) * f.speed
        wait_for(lambda: _recorded_since(run, fleet_back), 20,
                 "the recorder to write states again")
        t_rec_back = time.monotonic()

        after = [order("c", "s04", "s09"), order("d", "s13", "s03")]
        for o in after:
            f.client.submit(o)
        orders = before + after
        final = f.wait_final([o.order_id for o in orders], timeout=90)
        time.sleep(1.0)  # several recorder flush periods
        t_rec_kill = time.monotonic()
        assert f.recorder is not None
        stop(f.recorder, signal.SIGKILL)
        print(f"router down {t_up - t_down:.2f} s; all tokens back {t_back - t_up:.2f} s "
              f"after the new router listened, the recorder writing {t_rec_back - t_up:.2f} s")
        assert [s.state for s in final] == [OrderState.COMPLETED] * 4, final
        all_tasks = {t.task_id for o in orders for t in o.tasks}
        assert f.done_in_agent_logs() == {t: 1 for t in all_tasks}
        for rid in ("r1", "r2", "dispatcher"):
            assert f.watch.drop_time(rid, t_down - 1.0) is not None, f"{rid} never dropped"
        seen_plans = {p.revision for t, p in f.watch.plans_after(t_rec_back)
                      if t < t_rec_kill - 0.5}
        assert seen_plans, "no plan after the reconnection"

    fixed = tmp_path / "fixed.mcap"
    assert main(["log", "recover", str(run), str(fixed)]) == 0
    with RunReader(fixed) as r:
        assert r.indexed
        rec_plans = {m.revision for _, m in r.messages("robots/*/plan", model=Plan)}
        statuses = [m for _, m in r.messages("orders/*/status", model=OrderStatus)]
        late_states = {m.robot_id for _, m in r.messages("robots/*/state", model=RobotState)
                       if m.stamp > fleet_back}
    assert seen_plans <= rec_plans, seen_plans - rec_plans
    last = {s.order_id: s.state for s in statuses}
    assert all(last.get(o.order_id) == OrderState.COMPLETED for o in orders), last
    assert late_states == {"r1", "r2"}
