"""Hot standby end to end: a real 3-member etcd cluster, a real router, real agents.

One fleet for the module, as `up --ha 3 --etcd-tls DIR` starts it: its own 3-member
etcd cluster over TLS with client certificates required (gen_certs.sh's), three
dispatchers presenting etcd-client.pem, two agents at x10. So the production recipe's
TLS is what every takeover here goes through. Each test leaves at least two
dispatchers running. Takeover times are wall seconds from the fault to
the watcher's first plan of the new epoch (the new leader republishes every robot's
plan at once). The product target is LEASE_TTL_S + 1 s; benchmarks/failover.py
reports it PASS/MISS over 10 takeovers. Here the bound has LOAD_MARGIN_S on top: a
loaded machine delays the standby's poll, its campaign and its declarations.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from benchmarks.chaos import services_in_logs
from dispatcher.leader import LEASE_TTL_S
from schemas.robot import EventKind
from tests.ha.fleet import HaFleet, ha_fleet
from tests.procs import START_WALL_S, wait_for
from tests.reliability.harness import FLEET

pytestmark = pytest.mark.e2e

TARGET_S = LEASE_TTL_S + 1.0
LOAD_MARGIN_S = 6.0  # wall s a loaded 2-core machine may add to a takeover (see module doc)
ORDERS_WAIT_S = 120.0  # failure timeout: a few one-task orders take ~10 s at x10
PAUSE_S = LEASE_TTL_S + 2.0  # the paused leader sleeps past its lease


@pytest.fixture(scope="module")
def ha(etcd_certs: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[HaFleet]:
    # Three dispatchers: after the SIGKILL two are left, so no test waits for a restart.
    with ha_fleet(tmp_path_factory.mktemp("ha-fleet"), None, dispatchers=3,
                  etcd_tls=etcd_certs) as f:
        yield f


def _new_epoch_plan_seen(f: HaFleet, after: float, epoch: int, timeout: float) -> float:
    """When the watcher first saw a plan of an epoch above `epoch` (monotonic)."""
    def seen() -> float | None:
        with f.watch.lock:
            return next((t for t, p in f.watch.plans if t >= after and p.epoch > epoch), None)

    wait_for(lambda: seen() is not None, timeout, f"a plan of an epoch above {epoch}")
    t = seen()
    assert t is not None
    return t


def _exactly_once(f: HaFleet) -> None:
    """Every accepted order's task done once: in the journal read back from etcd, and in
    the agents' own logs (re-reports of a finished task are not services)."""
    counts = f.done_counts()
    tasks = {(o, f"{o}-0") for o in f.accepted}
    assert tasks <= set(counts) and all(counts[k] == 1 for k in tasks), counts
    served = services_in_logs(f.run_dir)  # what the robots did, from their own logs
    assert all(served[t] == 1 for _, t in tasks), served


def test_leader_sigkilled_mid_run_the_standby_takes_over(ha: HaFleet) -> None:
    """SIGKILL the leader while orders are served: the standby leads within the TTL + 1 s
    (plus the load margin), and every accepted order completes, each task once."""
    for s in ("s03", "s12", "s07", "s16"):
        ha.submit(s)
    wait_for(lambda: ha.watch.events_of(EventKind.TASK_DONE), ORDERS_WAIT_S, "a task done")
    leader, epoch = ha.leader_child()
    t_kill = time.monotonic()
    ha.fleet.kill(leader.name, signal.SIGKILL)
    t_new = _new_epoch_plan_seen(ha, t_kill, epoch, TARGET_S + LOAD_MARGIN_S + START_WALL_S)
    took = t_new - t_kill
    print(f"takeover after SIGKILL: {took:.2f} s (target {TARGET_S:g} s)")
    assert took <= TARGET_S + LOAD_MARGIN_S
    new, new_epoch = ha.leader_child()
    assert new is not leader and new_epoch > epoch
    ha.submit("s05")
    ha.wait_completed(ORDERS_WAIT_S)
    _exactly_once(ha)


def test_a_paused_leader_is_fenced_and_its_plans_dropped(ha: HaFleet) -> None:
    """SIGSTOP the leader right after it accepted an order (its planning run under way) for
    longer than its lease, then SIGCONT: etcd refuses its writes (the journal holds none
    of its epoch after the new leader's first), a plan of its epoch put on a robot's key
    is dropped by the agent, it stands by again, and every order completes once."""
    leader, epoch = ha.leader_child()
    ha.submit("s09")
    ha.fleet.kill(leader.name, signal.SIGSTOP)
    t_stop = time.monotonic()
    _new_epoch_plan_seen(ha, t_stop, epoch, TARGET_S + LOAD_MARGIN_S + START_WALL_S)
    _, new_epoch = ha.leader_child()
    time.sleep(max(0.0, PAUSE_S - (time.monotonic() - t_stop)))
    ha.fleet.kill(leader.name, signal.SIGCONT)
    wait_for(lambda: "standing by again" in leader.log_path.read_text(errors="replace"),
             START_WALL_S, "the old leader to stand by again", period=0.2)
    log = leader.log_path.read_text(errors="replace")
    assert f"etcd refused the write of epoch {epoch}: the leader key" in log, log[-2000:]
    assert f"now holds epoch {new_epoch}" in log
    epochs = [e for _, e in ha.log_epochs()]
    assert epochs == sorted(epochs) and new_epoch in epochs, epochs
    _stale_plan_is_dropped(ha, epoch, new_epoch)
    ha.submit("s14")
    ha.wait_completed(ORDERS_WAIT_S)
    _exactly_once(ha)


def _stale_plan_is_dropped(f: HaFleet, old: int, new: int) -> None:
    """A plan of the deposed epoch arriving late (as its cache re-served on reconnect
    would) is dropped by the real agent: without the epoch rule its new plan_id would be
    adopted."""
    import zenoh

    from fleetbus import open_session
    from schemas.keys import FleetKeys
    from schemas.transport import SessionSettings

    with f.watch.lock:
        stale = next(p for _, p in reversed(f.watch.plans) if p.epoch == old
                     and p.robot_id == "r1")
    wait_for(lambda: _drives_epoch(f, "r1", new), START_WALL_S, "r1 to drive a new plan")
    log = f.run_dir / "agent-r1.log"
    before = log.read_text(errors="replace").count("dropped plan")
    forged = stale.model_copy(update={"plan_id": "r1.stale", "revision": stale.revision + 10**6})
    with open_session(SessionSettings(connect=(f.fleet.plan.endpoint,))) as s:
        s.put(FleetKeys(FLEET).robot_plan("r1"), forged.to_bytes(),
              congestion_control=zenoh.CongestionControl.BLOCK)
        wait_for(lambda: log.read_text(errors="replace").count("dropped plan") > before,
                 START_WALL_S, "r1 to drop the deposed epoch's plan")
    time.sleep(0.5)
    with f.watch.lock:
        _, st = f.watch.states["r1"]
    assert st.plan_id != "r1.stale"


def _drives_epoch(f: HaFleet, rid: str, epoch: int) -> bool:
    """The robot's last state names a plan that only a leader of `epoch` sent (so it has
    seen that epoch: a republished plan keeps its id under the new epoch)."""
    with f.watch.lock:
        st = f.watch.states.get(rid)
        ids = {}
        for _, p in f.watch.plans:
            ids.setdefault((p.plan_id, p.revision), set()).add(p.epoch)
    return st is not None and ids.get((st[1].plan_id or "", st[1].revision or -1)) == {epoch}


def test_an_etcd_member_killed_the_fleet_goes_on(ha: HaFleet) -> None:
    """The member every dispatcher talks to first is SIGKILLed: they fail over to the other
    two (a majority, over TLS) and orders go on completing, each task once."""
    member = ha.fleet.etcd_members[0].name
    ha.fleet.kill(member, signal.SIGKILL)
    try:
        for s in ("s02", "s11"):
            ha.submit(s)
        ha.wait_completed(ORDERS_WAIT_S)
        _exactly_once(ha)
        holder = ha.leader()
        print(f"leader after the member loss: {holder}")
    finally:
        ha.fleet.restart(member)


def test_the_journal_stays_in_etcd_with_every_order(ha: HaFleet) -> None:
    """Read back from etcd: every accepted order is there and final."""
    from dispatcher.etcd_journal import EtcdJournal

    j = EtcdJournal(ha.etcd(), ha.root)
    try:
        snap = j.load(keep_final=1000)
    finally:
        j.close()
    assert {o.order_id for o in snap.orders} >= set(ha.accepted)
    assert all(o.state.final for o in snap.orders)
