"""Leader election on etcd: a lease kept alive, a campaign on the leader key, the epoch.

Every dispatcher of a fleet campaigns on `<prefix>/<fleet>/leader` (`antfleet/<fleet>/leader`
with the default prefix) by creating the key on its own lease, in a transaction that
succeeds only while the key does not exist. The winner's **epoch** is the key's create
revision: etcd's revisions only grow, so a later leader always has a higher epoch. The
key lives as long as the lease: a leader that is killed, paused or cut off stops renewing
it and etcd deletes the key LEASE_TTL_S after the last renewal (etcd's expiry checks add
up to 0.5 s), and the next campaign succeeds.

The epoch fences the old leader twice:
- etcd: every journal write is conditioned on the key's create revision being the
  writer's epoch (`dispatcher.etcd_journal`), so a deposed leader's writes fail;
- the robots: plans carry the epoch and agents drop plans of an epoch lower than the
  highest they have seen (`robot_agent.follower`).

Locally, `Lease.valid()` is how long the lease is surely still alive: until the time
the last successful renewal was *sent* plus its TTL, less a margin. etcd restarted the
TTL no earlier than it received the renewal, and an etcd leader change only extends
leases, so while `valid()` holds no other dispatcher can have won. The leader publishes
only then; a process that stalls past it (SIGSTOP, swap) finds `valid()` false when it
wakes up, before it can do anything else. Zenoh liveliness plays no part: a token says
a process has a router, not that it holds the lease.

Measured here (3 members on loopback, 2 cores): a renewal takes 10-20 ms, 250 ms at a
load average of 20; a lease not renewed is gone 2.0-2.5 s after its last renewal with a
TTL of 2 s. LEASE_TTL_S = 3 with a renewal every 0.5 s tolerates five renewals lost in a
row, or a stall of 2.5 s, before a spurious takeover, and keeps a takeover near 3-3.5 s.
"""

from __future__ import annotations

import json
import os
import socket
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from dispatcher.etcd_client import EtcdClient, EtcdError, created_at, put_op, range_op

LEASE_TTL_S = 3
KEEPALIVE_S = 0.5
VALIDITY_MARGIN_S = 0.25
RENEW_RETRY_S = 0.4  # one renewal's failover rounds; the loop tries again KEEPALIVE_S later


@dataclass(frozen=True)
class Holder:
    """Who holds the leader key, as its value says, and since which revision (the epoch)."""

    name: str
    epoch: int


def holder_of(value: bytes, epoch: int) -> Holder:
    try:
        name = str(json.loads(value).get("name", "?"))
    except (ValueError, AttributeError):
        name = "?"
    return Holder(name, epoch)


def candidate_name(incarnation: str) -> str:
    return f"{socket.gethostname()}/{os.getpid()}/{incarnation}"


class Lease:
    """An etcd lease, renewed every KEEPALIVE_S by a thread of its own (its own client)."""

    def __init__(self, make_client: Callable[[], EtcdClient], ttl: int = LEASE_TTL_S,
                 period: float = KEEPALIVE_S) -> None:
        self._client = make_client()
        self.ttl = ttl
        self.period = period
        self.id = 0
        self.lost = threading.Event()  # etcd says the lease is gone
        self._good_until = 0.0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.renewals: deque[float] = deque(maxlen=10_000)  # wall seconds each renewal took
        self.failures = 0

    def grant(self) -> None:
        """A new lease (after none, or a lost one), kept alive from now on."""
        self.stop(revoke=True)
        sent = time.monotonic()
        lease_id, ttl = self._client.grant(self.ttl)
        with self._lock:
            self.id, self._good_until = lease_id, sent + ttl - VALIDITY_MARGIN_S
        self.lost.clear()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="lease", daemon=True)
        self._thread.start()

    def valid(self) -> bool:
        """The lease is surely alive on etcd now (module docstring)."""
        with self._lock:
            return not self.lost.is_set() and time.monotonic() < self._good_until

    def remaining(self) -> float:
        with self._lock:
            return self._good_until - time.monotonic()

    def _run(self) -> None:
        while not self._stop.wait(self.period):
            sent = time.monotonic()
            try:
                ttl = self._client.keepalive(self.id, retry_s=RENEW_RETRY_S)
            except EtcdError:
                self.failures += 1
                continue
            self.renewals.append(time.monotonic() - sent)
            if ttl <= 0:
                self.lost.set()
                return
            with self._lock:
                self._good_until = max(self._good_until, sent + ttl - VALIDITY_MARGIN_S)

    def stop(self, revoke: bool) -> None:
        """Stop renewing; `revoke` also ends the lease now (its keys go at once)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=RENEW_RETRY_S + 3.0)
            self._thread = None
        if revoke and self.id and not self.lost.is_set():
            try:
                self._client.revoke(self.id, retry_s=1.0)
            except EtcdError:
                pass  # it expires by itself within its TTL
        with self._lock:
            self._good_until = 0.0
        self.lost.set()

    def close(self) -> None:
        self.stop(revoke=True)
        self._client.close()


def campaign(client: EtcdClient, key: str, lease: Lease, name: str) -> int | None:
    """Create the leader key on `lease` if nobody holds it; the epoch if this won."""
    value = json.dumps({"name": name}).encode()
    ok, _, rev = client.txn([created_at(key, 0)], [put_op(key, value, lease.id)],
                            [range_op(key)])
    return rev if ok else None


def read_holder(client: EtcdClient, key: str) -> Holder | None:
    kvs, _, _ = client.range(key)
    return holder_of(kvs[0].value, kvs[0].create_revision) if kvs else None


def resign(client: EtcdClient, key: str, epoch: int) -> bool:
    """Delete the leader key if it is still ours at `epoch` (an orderly hand-over)."""
    ok, _, _ = client.txn([created_at(key, epoch)],
                          [{"request_delete_range": range_op(key)["request_range"]}])
    return ok


def renewal_summary(lease: Lease) -> str:
    xs = sorted(lease.renewals)
    if not xs:
        return f"renewals n=0 failures={lease.failures}"
    p50 = xs[len(xs) // 2]
    return (f"renewals n={len(xs)} p50={1e3 * p50:.0f}ms max={1e3 * xs[-1]:.0f}ms "
            f"failures={lease.failures}")


__all__ = ["Holder", "KEEPALIVE_S", "LEASE_TTL_S", "Lease", "campaign", "candidate_name",
           "holder_of", "read_holder", "renewal_summary", "resign"]
