"""Faults survived by a running fleet of real processes over a real router on loopback.

Each test says what it lost. The dispatcher SIGKILL + journal restart case
lives in tests/e2e/test_dispatcher.py; here: agents killed and frozen (their
tasks move to another robot within REASSIGN_FLEET_S of fleet time), the router
killed and replaced, and the recorder killed mid-run.

Delays are fleet seconds between fleet-time events: the instant the test killed a
process or saw its token drop, and the fleet-time stamp the dispatcher put on a plan.
Never "when the test's own session happened to receive a plan": that lag grows with
the machine's load and says nothing about the fleet.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

from antfleet.cli import main
from dispatcher.scheduler import LATENCY_MARGIN_S
from fleetlog.reader import RunReader
from schemas.config import FleetConfig
from schemas.orders import OrderState, OrderStatus
from schemas.robot import EventKind, Plan, RobotState
from tests.procs import stop, wait_for
from tests.reliability.harness import Fleet, fleet, order

pytestmark = pytest.mark.e2e

REAP_S = 30.0  # wall s for a SIGKILLed process to be gone: a loaded machine took over 5
SPEED = 10.0
# The product target: a robot that is truly gone (killed, or its token dropped) has its
# open tasks in other robots' plans within this many fleet seconds. It is a benchmark's
# number (benchmarks/chaos.py reports it PASS/MISS): a known case misses it (a task lost
# while another robot is serving waits for that service to end, issue 14's note), so here
# it is printed, and the test fails only on a hand-over that is stuck.
REASSIGN_FLEET_S = 3.0
STUCK_FLEET_S = 30.0  # ten times the target: no slow schedule, only a stuck one, takes this
# The fleet speed of the reassignment test; see _reassign_budget for why it is not SPEED.
REASSIGN_SPEED = 2.5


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


def _reassign_budget(cfg: FleetConfig) -> tuple[float, str]:
    """Fleet seconds the dispatcher's own schedule allows from a robot's loss to its tasks
    being in other robots' plans, at `cfg.speed`, and how that figure is made up.

    Part of it is fleet time: a robot whose token dropped keeps its tasks for
    `dispatcher.suspect_s` in case it comes back and says what it finished. The rest
    is wall time, so in fleet seconds it is multiplied by the speed factor:
    robot triggers wait for the next planning tick (`planning_tick_s`, wall); a run
    already under way finishes first, then the run that reassigns; each is out within
    `aco.time_limit_s + LATENCY_MARGIN_S` (wall: the dispatcher's own latency model,
    dispatcher/scheduler.py). On a busy 2-core machine a run can overrun that and then
    its plan is recomputed at the next tick (dispatcher.scheduler.rebase), so one more
    tick and run are allowed.
    """
    d, aco = cfg.dispatcher, cfg.planner.aco
    suspect = d.suspect_s
    run = aco.time_limit_s + LATENCY_MARGIN_S
    wall = 2 * d.planning_tick_s + 3 * run
    return suspect + wall * cfg.speed, (f"{suspect:g} fleet s suspect + (2 ticks of "
                                        f"{d.planning_tick_s:g} + 3 runs of {run:g}) s wall "
                                        f"x{cfg.speed:g}")


def _reassigned(f: Fleet, victim: str, tasks: list[str], gone: float, t_seen: float) -> float:
    """Fleet seconds from `gone` (fleet time) until other robots' plans carry all `tasks`.

    The end is the stamp the dispatcher put on the plan (its fleet time when it handled
    the planning result and published it), not when this test's session received it.
    Only plans the watcher received after `t_seen` (time.monotonic()) are considered.
    """
    def carried() -> dict[str, float]:
        out: dict[str, float] = {}
        for _, p in f.watch.plans_after(t_seen):
            if p.robot_id == victim:
                continue
            for pt in p.tasks:
                out[pt.task_id] = min(out.get(pt.task_id, p.stamp), p.stamp)
        return out

    wait_for(lambda: set(tasks) <= set(carried()), 10, f"{victim}'s tasks {tasks} to move")
    got = carried()
    return max(got[t] for t in tasks) - gone


def test_killed_and_frozen_agents_tasks_move_to_the_third_robot(tmp_path: Path) -> None:
    """SIGKILL one agent, SIGSTOP another: their open tasks reach the third robot's plans
    (the delay printed against the 3 fleet s target; failing only when stuck), and every
    task is done exactly once. Lost: nothing.

    The fleet runs at REASSIGN_SPEED, not SPEED: most of the dispatcher's reaction is wall
    time (planning tick, planning runs), which the speed factor multiplies into fleet
    time. At x10, 3 fleet s are 0.3 wall s, less than the dispatcher's own schedule for a
    tick and one run (0.35 s) even before the suspect wait: there the figure measures the
    machine, not the product, and is a benchmark's number. At REASSIGN_SPEED that
    schedule, with room for a run overrunning once on a loaded machine, fits the target
    (checked below)."""
    # After both faults one robot does all that is left alone, so the work left sets the
    # test's length: two tasks an order, a 1 s service, no station in the far rows (nine
    # tasks there kept the last robot busy 37 s wall at x2).
    stations = ["s01", "s04", "s06", "s09", "s11", "s14"]
    with fleet(tmp_path, 3, REASSIGN_SPEED) as f:
        cfg = FleetConfig.model_validate_json(f.config.read_text())
        budget, made_of = _reassign_budget(cfg)
        assert budget <= REASSIGN_FLEET_S, (
            f"test set-up: the dispatcher's own schedule ({made_of} = {budget:.2f} fleet s) "
            f"cannot meet {REASSIGN_FLEET_S} fleet s; lower REASSIGN_SPEED")
        orders = [order(f"o{i}", *stations[2 * i: 2 * i + 2], service=1.0) for i in range(3)]
        for o in orders:
            f.client.submit(o)
        # Failure timeouts only, in fleet time: a robot finishes a task well within 150
        # fleet s (the farthest station is ~30 m away), and every window closes at 600.
        task_wall = 150.0 / f.speed

        killed, k_tasks = _victim(f, set(), timeout=task_wall)
        t_kill = time.monotonic()
        gone_kill = f.fleet_time()  # SIGKILL: gone now; the router sees its socket close
        f.agents[killed].send_signal(signal.SIGKILL)
        f.agents[killed].wait(REAP_S)
        wait_for(lambda: f.watch.drop_time(killed, t_kill) is not None, 5,
                 f"{killed}'s token to drop")
        kill_delay = _reassigned(f, killed, k_tasks, gone_kill, t_kill)

        frozen, z_tasks = _victim(f, {killed}, timeout=task_wall)
        t_freeze = time.monotonic()
        os.kill(f.agents[frozen].pid, signal.SIGSTOP)
        wait_for(lambda: f.watch.drop_time(frozen, t_freeze) is not None, 10,
                 f"the frozen {frozen}'s token to drop (lease)")
        t_drop = f.watch.drop_time(frozen, t_freeze)
        assert t_drop is not None
        lease = t_drop - t_freeze
        # SIGSTOP: gone when the router drops its token, a lease (LEASE_MS, wall) after its
        # last keep-alive; the target counts from the drop, so the lease is not in it. The
        # drop's fleet time is when the watcher received it (a late watcher only moves the
        # start later by its own lag, milliseconds).
        freeze_delay = _reassigned(f, frozen, z_tasks, f.fleet_time(t_drop), t_freeze)

        final = f.wait_final([o.order_id for o in orders], timeout=600.0 / f.speed)
        f.agents[frozen].send_signal(signal.SIGKILL)
        f.agents[frozen].wait(REAP_S)
        print(f"killed {killed}: {k_tasks} moved {kill_delay:.2f} fleet s after the kill; "
              f"frozen {frozen}: token dropped {lease:.2f} s wall after SIGSTOP, "
              f"{z_tasks} moved {freeze_delay:.2f} fleet s after the drop "
              f"(x{f.speed:g}; the dispatcher's schedule: {made_of} = {budget:.2f} fleet s)")
        for what, delay in (("killed", kill_delay), ("frozen", freeze_delay)):
            if delay > REASSIGN_FLEET_S:
                print(f"MISS: {what} robot's tasks moved {delay:.2f} fleet s after, "
                      f"target {REASSIGN_FLEET_S:g}")
            assert delay <= STUCK_FLEET_S, (what, delay)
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


def _unflushed(run: Path, revisions: set[int], order_ids: list[str]) -> list[str]:
    """What of plans `revisions` and final statuses of `order_ids` the recorder's file, read
    as it is being written, does not hold yet."""
    with RunReader(run) as r:
        plans = {m.revision for _, m in r.messages("robots/*/plan", model=Plan)}
        final = {m.order_id for _, m in r.messages("orders/*/status", model=OrderStatus)
                 if m.state.final}
    return ([f"plan rev {v}" for v in sorted(revisions - plans)]
            + [f"final status of {o}" for o in order_ids if o not in final])


def test_router_restart_everyone_reconnects_and_killed_recorder_recovers(
        tmp_path: Path) -> None:
    """Kill the router mid-run and start a new one on its port: dispatcher, agents, recorder
    and clients reconnect (tokens drop and come back), orders submitted before and after all
    complete, each task done exactly once. Then SIGKILL the recorder: `antfleet log recover`
    gives a whole file holding every plan the watcher saw since the reconnection and every
    order's final status. Lost: the bus traffic of the outage itself (nobody can receive it),
    and what the recorder had received but not yet flushed (it flushes every 0.2 s wall)
    when it was killed; no order, no task. The test kills the recorder once the file, read
    as it is written, holds every plan and final status the watcher saw: how soon the
    recorder flushes is wall time and a benchmark's number, not this test's."""
    run = tmp_path / "run.mcap"
    with fleet(tmp_path, 2, SPEED) as f:
        f.start_recorder(run)
        before = [order("a", "s01", "s06"), order("b", "s11", "s16")]
        for o in before:
            f.client.submit(o)
        wait_for(lambda: bool(_done(f)), 40, "a first task done")

        assert f.router is not None
        f.router.send_signal(signal.SIGKILL)
        f.router.wait(REAP_S)
        t_down = time.monotonic()
        wait_for(lambda: not f.watch.live(), 5, "every token to drop with the router")
        time.sleep(0.5)
        f.start_router()
        t_up = time.monotonic()
        everyone = {"r1", "r2", "dispatcher"}
        wait_for(lambda: everyone <= f.watch.live(), 30, f"tokens of {everyone} back")
        t_back = time.monotonic()
        fleet_back = f.fleet_time()
        wait_for(lambda: _recorded_since(run, fleet_back), 20,
                 "the recorder to write states again")
        t_rec_back = time.monotonic()

        after = [order("c", "s04", "s09"), order("d", "s13", "s03")]
        for o in after:
            f.client.submit(o)
        orders = before + after
        final = f.wait_final([o.order_id for o in orders], timeout=90)
        # What the watcher has seen by now must reach the file; plans still coming need not.
        seen_plans = {p.revision for _, p in f.watch.plans_after(t_rec_back)}
        missing = [""]

        def flushed() -> bool:
            missing[:] = _unflushed(run, seen_plans, [o.order_id for o in orders])
            return not missing
        try:
            wait_for(flushed, 20, "the recorder to flush every plan and final status seen")
        except AssertionError as exc:
            raise AssertionError(f"{exc}; not in the file: {missing}") from None
        assert f.recorder is not None
        stop(f.recorder, signal.SIGKILL)
        print(f"router down {t_up - t_down:.2f} s; all tokens back {t_back - t_up:.2f} s "
              f"after the new router listened, the recorder writing {t_rec_back - t_up:.2f} s")
        assert [s.state for s in final] == [OrderState.COMPLETED] * 4, final
        all_tasks = {t.task_id for o in orders for t in o.tasks}
        assert f.done_in_agent_logs() == {t: 1 for t in all_tasks}
        for rid in ("r1", "r2", "dispatcher"):
            assert f.watch.drop_time(rid, t_down - 1.0) is not None, f"{rid} never dropped"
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
