"""Leader election on the real cluster: one winner, the epoch, expiry, the fence."""

from __future__ import annotations

import time

import pytest

from antfleet.etcd_local import LocalCluster
from dispatcher.etcd_journal import Deposed, EtcdJournal, Fence, JournalKeys
from dispatcher.journal import SaveMeta
from dispatcher.leader import Lease, campaign, read_holder, resign
from tests.ha.helpers import client_of, fresh_root

EXPIRY_WAIT_S = 30.0  # failure timeout: a 2 s lease is gone 2.0-2.5 s after its last renewal


def test_one_candidate_wins_and_the_epoch_is_the_key_revision(
        etcd_cluster: LocalCluster) -> None:
    keys = JournalKeys(fresh_root())
    c = client_of(etcd_cluster)
    a, b = Lease(lambda: client_of(etcd_cluster)), Lease(lambda: client_of(etcd_cluster))
    a.grant()
    b.grant()
    try:
        ea = campaign(c, keys.leader, a, "a")
        assert ea is not None and campaign(c, keys.leader, b, "b") is None
        holder = read_holder(c, keys.leader)
        assert holder is not None and (holder.name, holder.epoch) == ("a", ea)
        assert a.valid() and b.valid()
        assert resign(c, keys.leader, ea)  # an orderly hand-over: the key goes at once
        eb = campaign(c, keys.leader, b, "b")
        assert eb is not None and eb > ea
    finally:
        a.close()
        b.close()
        c.close()


def test_a_leader_that_stops_renewing_is_deposed_and_cannot_write(
        etcd_cluster: LocalCluster) -> None:
    """As a paused leader: its lease expires, another wins a higher epoch, and its next
    journal write is refused by etcd; it knows itself that its lease is no longer valid."""
    root = fresh_root()
    keys = JournalKeys(root)
    ca, cb = client_of(etcd_cluster), client_of(etcd_cluster)
    a = Lease(lambda: client_of(etcd_cluster), ttl=2)
    b = Lease(lambda: client_of(etcd_cluster), ttl=2)
    a.grant()
    b.grant()
    try:
        ea = campaign(ca, keys.leader, a, "a")
        assert ea is not None
        ja = EtcdJournal(ca, root)
        ja.fence = Fence(keys.leader, ea)
        ja.write([SaveMeta("by", "a")])
        a.period = 3600.0  # the renewal thread sleeps from its next round on: paused
        t0 = time.monotonic()
        while read_holder(cb, keys.leader) is not None:
            assert time.monotonic() - t0 < EXPIRY_WAIT_S, "lease never expired"
            time.sleep(0.02)
        print(f"leader key gone {time.monotonic() - t0:.2f} s after renewals stopped")
        eb = campaign(cb, keys.leader, b, "b")
        assert eb is not None and eb > ea
        assert not a.valid()
        with pytest.raises(Deposed, match=f"epoch {ea}.*epoch {eb}"):
            ja.write([SaveMeta("by", "a again")])
        jb = EtcdJournal(cb, root)
        jb.fence = Fence(keys.leader, eb)
        jb.write([SaveMeta("by", "b")])
        assert EtcdJournal(client_of(etcd_cluster), root).state.meta == {"by": "b"}
    finally:
        a.close()
        b.close()
