"""A hot-standby fleet of real processes for the failover tests and benchmarks/failover.py.

`antfleet.launcher` as `up --ha 2` starts it: the embedded router on a free loopback
port, two dispatchers on an etcd journal (a prefix of its own on the given cluster),
and the agents. The test's own session watches the bus (`Watch`), a client submits
with retries (a reply lost to a takeover is retried; a resubmission is idempotent),
and the journal is read back from etcd to count completions.
"""

from __future__ import annotations

import secrets
import signal
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from antfleet.launcher import Child, FleetProcesses, LaunchPlan, free_tcp_endpoint
from dispatcher.client import ClientError, FleetClient, NoDispatcher
from dispatcher.etcd_client import EtcdClient, parse_etcd_url, prefix_end
from dispatcher.etcd_journal import EtcdJournal, JournalKeys, fleet_root
from dispatcher.etcd_security import PLAIN, EtcdSecurity, load_security
from dispatcher.leader import Holder, read_holder
from fleetbus import open_session
from schemas.config import FleetConfig
from schemas.orders import Order, OrderState
from schemas.transport import SessionSettings
from tests.procs import START_WALL_S, wait_for, write_fast_fleet
from tests.reliability.harness import FLEET, Watch, order

SUBMIT_WAIT_S = 60.0  # failure timeout for one order to be accepted across a takeover


@dataclass
class HaFleet:
    fleet: FleetProcesses
    watch: Watch
    client: FleetClient
    url: str
    root: str
    speed: float
    security: EtcdSecurity = PLAIN
    accepted: list[str] = field(default_factory=list)
    _n: int = 0

    @property
    def run_dir(self) -> Path:
        return self.fleet.plan.run_dir

    def etcd(self) -> EtcdClient:
        return EtcdClient(parse_etcd_url(self.url).endpoints, retry_s=10.0,
                          security=self.security)

    def leader(self) -> Holder | None:
        c = self.etcd()
        try:
            return read_holder(c, JournalKeys(self.root).leader)
        finally:
            c.close()

    def leader_child(self) -> tuple[Child, int]:
        """The dispatcher child that holds the leader key, and its epoch."""
        wait_for(lambda: self.leader() is not None, START_WALL_S, "a leader")
        holder = self.leader()
        assert holder is not None
        pid = int(holder.name.split("/")[1])
        child = next(c for c in self.fleet.children if c.proc is not None and c.proc.pid == pid)
        return child, holder.epoch

    def submit(self, *stations: str) -> str:
        """Submit an order of one task per station, retried until accepted."""
        self._n += 1
        o = order(f"o{self._n}", *stations)
        self._submit(o)
        self.accepted.append(o.order_id)
        return o.order_id

    def _submit(self, o: Order) -> None:
        deadline = time.monotonic() + SUBMIT_WAIT_S
        while True:
            try:
                self.client.submit(o)
                return
            except (NoDispatcher, ClientError):
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)

    def wait_completed(self, timeout: float) -> None:
        """Every accepted order final and completed (the status the watcher saw last)."""
        wait_for(lambda: self.watch.final(self.accepted), timeout,
                 f"orders {self.accepted} final")
        states = {o: s.state for o in self.accepted if (s := self.watch.last(o)) is not None}
        assert set(states.values()) == {OrderState.COMPLETED}, states

    def done_counts(self) -> dict[tuple[str, str], int]:
        """task_done events in the journal, read back from etcd."""
        j = EtcdJournal(self.etcd(), self.root)
        try:
            return j.done_counts()
        finally:
            j.close()

    def log_epochs(self) -> list[tuple[int, int]]:
        """(seq, epoch) of every log entry in etcd, in seq order."""
        import json
        import zlib

        c = self.etcd()
        keys = JournalKeys(self.root)
        try:
            kvs, _, _ = c.range(keys.log, prefix_end(keys.log))
        finally:
            c.close()
        out = []
        for kv in kvs:
            assert kv.value[:1] == b"Z"
            out.append((keys.seq_of(kv.key), int(json.loads(zlib.decompress(kv.value[1:]))
                                                     ["epoch"])))
        return out

    def restart(self, child: Child) -> None:
        """Start a dispatcher that was killed again; wait until it stands by."""
        n = child.log_path.read_text(errors="replace").count("standby for fleet")
        self.fleet.restart(child.name)
        wait_for(lambda: child.log_path.read_text(errors="replace").count(
            "standby for fleet") > n, START_WALL_S, f"{child.name} to stand by again",
            period=0.2)

    def log(self) -> str:
        return "\n".join(f"--- {p.name}\n" + p.read_text(errors="replace")[-3000:]
                         for p in sorted(self.run_dir.glob("*.log")))


def both_dispatchers_up(f: HaFleet) -> bool:
    """One leads and the other logged that it stands by for it."""
    names = [c for c in f.fleet.children if c.name.startswith("dispatcher")]
    serving = [c for c in names if "standby for fleet" in c.log_path.read_text(errors="replace")
               or "leader " in c.log_path.read_text(errors="replace")]
    return len(serving) == len(names) and all(c.running for c in names)


def tls_security(certs: Path) -> EtcdSecurity:
    """The dispatchers' TLS for a cluster with gen_certs.sh's certificates in `certs`."""
    return load_security(True, str(certs / "etcd-ca.pem"), str(certs / "etcd-client.pem"),
                         str(certs / "etcd-client.key"))


@contextmanager
def ha_fleet(tmp: Path, cluster_url: str | None, robots: int = 2, speed: float = 10.0,
             dispatchers: int = 2, etcd_tls: Path | None = None) -> Iterator[HaFleet]:
    """Router, `dispatchers` on etcd, agents; all up; then stopped. On `cluster_url`'s
    cluster under a prefix of their own, or (None) on a cluster the launcher starts,
    over TLS with `etcd_tls` (gen_certs.sh's directory) as `up --ha --etcd-tls` does."""
    url = None if cluster_url is None else \
        cluster_url.rsplit("/", 1)[0] + "/" + f"ha{secrets.token_hex(3)}"
    cfg_path = write_fast_fleet(tmp, FLEET, robots, speed)
    cfg = FleetConfig.model_validate_json(cfg_path.read_text())
    plan = LaunchPlan(config=cfg, config_path=cfg_path, run_dir=tmp, endpoint=free_tcp_endpoint(),
                      embedded_router=True, ha=dispatchers, etcd=url, etcd_tls=etcd_tls)
    fleet = FleetProcesses(plan)
    fleet.start()
    url = fleet.journal_url
    assert url is not None
    prefix = url.rsplit("/", 1)[1]
    subs: list[Any] = []
    try:
        with open_session(SessionSettings(connect=(plan.endpoint,))) as session:
            watch = Watch()
            subs = watch.attach(session)
            client = FleetClient(SessionSettings(connect=(plan.endpoint,)), fleet=FLEET,
                                 timeout=10.0)
            f = HaFleet(fleet, watch, client, url, fleet_root(prefix, FLEET), speed,
                        tls_security(etcd_tls) if etcd_tls else PLAIN)
            try:
                ids = {r.robot_id for r in cfg.robots}
                wait_for(lambda: ids <= watch.live(), START_WALL_S, "agents alive")
                wait_for(lambda: both_dispatchers_up(f), START_WALL_S, "both dispatchers",
                         period=0.2)
                yield f
            except BaseException:
                print(f.log())
                raise
            finally:
                client.close()
                for s in subs:
                    s.undeclare()
    finally:
        for c in fleet.children:  # a paused process would not hear SIGINT
            if c.proc is not None and c.proc.poll() is None:
                c.proc.send_signal(signal.SIGCONT)
        running = {c.name for c in fleet.children if c.running}
        codes = fleet.stop()
    # Leader or standby, a dispatcher stops cleanly on SIGINT (the leader resigns).
    unclean = {n: codes[n] for n in running if n.startswith("dispatcher") and codes[n] != 0}
    assert not unclean, f"dispatchers exited uncleanly: {unclean}"


__all__ = ["HaFleet", "both_dispatchers_up", "ha_fleet", "tls_security"]
