"""Small helpers for tests against the real etcd cluster."""

from __future__ import annotations

import secrets

from antfleet.etcd_local import LocalCluster
from dispatcher.etcd_client import EtcdClient, created_at, parse_etcd_url, put_op
from dispatcher.etcd_journal import EtcdJournal, Fence, JournalKeys


def client_of(cluster: LocalCluster, retry_s: float = 6.0) -> EtcdClient:
    return EtcdClient(parse_etcd_url(cluster.url).endpoints, retry_s=retry_s)


def fresh_root() -> str:
    """A key prefix no other test uses."""
    return f"t{secrets.token_hex(4)}/fleet/"


def claim(client: EtcdClient, root: str) -> Fence:
    """Create the leader key (no lease): a fence for writing tests."""
    key = JournalKeys(root).leader
    ok, _, rev = client.txn([created_at(key, 0)], [put_op(key, b"test")])
    assert ok
    return Fence(key, rev)


def writer(cluster: LocalCluster, root: str, **kw: int) -> EtcdJournal:
    j = EtcdJournal(client_of(cluster), root, **kw)
    j.fence = claim(j.client, root)
    return j
