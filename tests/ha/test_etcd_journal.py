"""The etcd journal against a real 3-member cluster: read back, fenced, bounded, chunked."""

from __future__ import annotations

import random

import pytest

from antfleet.etcd_local import LocalCluster
from dispatcher import etcd_journal
from dispatcher.etcd_client import (
    EtcdClient,
    EtcdError,
    b64,
    delete_op,
    parse_etcd_url,
    prefix_end,
)
from dispatcher.etcd_journal import Deposed, EtcdJournal
from dispatcher.journal import SaveMeta, SavePlan
from schemas.robot import Plan, Waypoint
from tests.ha.helpers import claim, client_of, fresh_root, writer
from tests.ha.test_journal_state import core_batches


def test_what_the_leader_writes_another_reader_loads(etcd_cluster: LocalCluster) -> None:
    """A core's batches written through etcd come back whole to a second reader."""
    root = fresh_root()
    w = writer(etcd_cluster, root)
    for b in core_batches():
        w.write(b)
    r = EtcdJournal(client_of(etcd_cluster), root)
    assert r.seq == w.seq > 0
    assert r.load() == w.state.load() and r.load().orders
    assert r.done_counts() == w.done_counts() == {("o1", "t0"): 1}
    w.write([SaveMeta("k", "v")])
    n, _ = r.catch_up()
    assert n == 1 and r.state.meta["k"] == "v"
    w.close()
    r.close()


def test_a_write_under_a_lost_leader_key_is_refused(etcd_cluster: LocalCluster) -> None:
    """The leader key recreated by another: the old writer's write fails, nothing lands."""
    root = fresh_root()
    w = writer(etcd_cluster, root)
    w.write([SaveMeta("a", "1")])
    w.client.post("kv/deleterange", delete_op(w.keys.leader)["request_delete_range"])
    other = claim(w.client, root)
    assert other.epoch > w.fence.epoch  # type: ignore[union-attr]
    with pytest.raises(Deposed, match=f"epoch {other.epoch}"):
        w.write([SaveMeta("a", "2")])
    r = EtcdJournal(client_of(etcd_cluster), root)
    assert r.seq == 1 and r.state.meta == {"a": "1"}
    w.close()
    r.close()


def test_snapshots_and_compaction_keep_the_store_bounded(etcd_cluster: LocalCluster) -> None:
    """100 batches with a snapshot every 20: at most 20 log keys stay, a new reader loads
    the same state from the snapshot, and old history is compacted away."""
    root = fresh_root()
    w = writer(etcd_cluster, root, snapshot_every=20)
    first_rev = w.client.range(w.keys.leader)[2]
    for i in range(100):
        w.write([SaveMeta(f"k{i % 7}", str(i))])
    kvs, _, _ = w.client.range(w.keys.journal, prefix_end(w.keys.journal))
    logs = [kv for kv in kvs if kv.key.startswith(w.keys.log)]
    assert w.stats.snapshots == 5 and len(logs) <= 20 and len(kvs) <= 20 + 2
    r = EtcdJournal(client_of(etcd_cluster), root)
    assert r.seq == 100 and r.state.meta == w.state.meta
    with pytest.raises(EtcdError, match="compacted"):
        w.client.range(w.keys.leader, revision=first_rev)
    w.close()
    r.close()


def test_a_reader_left_behind_by_a_snapshot_loads_it_again(etcd_cluster: LocalCluster) -> None:
    root = fresh_root()
    w = writer(etcd_cluster, root, snapshot_every=10)
    w.write([SaveMeta("x", "0")])
    r = EtcdJournal(client_of(etcd_cluster), root)
    for i in range(30):
        w.write([SaveMeta("x", str(i + 1))])
    r.catch_up()
    assert r.seq == 31 and r.state.meta == {"x": "30"} and r.stats.resyncs == 2
    w.close()
    r.close()


def test_a_batch_larger_than_a_request_is_written_in_chunks(
        etcd_cluster: LocalCluster, monkeypatch: pytest.MonkeyPatch) -> None:
    """Plans of incompressible waypoints past CHUNK_BYTES (64 KiB here, 1 MiB in use):
    written in parts, read back whole."""
    monkeypatch.setattr(etcd_journal, "CHUNK_BYTES", 64 << 10)
    rnd = random.Random(7)
    one = Plan(stamp=0.0, robot_id="r0", plan_id="r0.x", revision=0, waypoints=[
        Waypoint(x=rnd.random(), y=rnd.random(), theta=rnd.random(), t=float(i))
        for i in range(2500)])
    # zlib's window (32 KiB) is far shorter than a plan: copies do not compress away.
    plans = [SavePlan(one.model_copy(update={"robot_id": f"r{k}", "plan_id": f"r{k}.x",
                                             "revision": k})) for k in range(3)]
    root = fresh_root()
    w = writer(etcd_cluster, root)
    w.write(plans)
    assert w.stats.chunked == 1 and w.stats.bytes > 3 * etcd_journal.CHUNK_BYTES
    r = EtcdJournal(client_of(etcd_cluster), root)
    assert r.load().plans == w.state.load().plans and len(r.state.plans) == 3
    w.close()
    r.close()


def test_a_dead_member_is_skipped(etcd_cluster: LocalCluster) -> None:
    """Endpoints listing a port nobody listens on first: calls fail over to the live ones."""
    from tests.procs import free_port

    live = parse_etcd_url(etcd_cluster.url).endpoints
    c = EtcdClient((("127.0.0.1", free_port()), *live), retry_s=2.0)
    root = fresh_root()
    j = EtcdJournal(c, root)
    j.fence = claim(c, root)
    j.write([SaveMeta("a", "b")])
    assert c.failovers >= 1 and j.seq == 1
    j.close()


def test_parts_a_dead_writer_left_do_not_spoil_the_next_entry(
        etcd_cluster: LocalCluster, monkeypatch: pytest.MonkeyPatch) -> None:
    """A leader wrote parts of entry 2 and of a snapshot and died before their headers;
    the next leader's entry 2 reads back whole, and its snapshot clears the strays."""
    monkeypatch.setattr(etcd_journal, "CHUNK_BYTES", 16)
    root = fresh_root()
    w = writer(etcd_cluster, root, snapshot_every=3)
    w.write([SaveMeta("a", "1")])
    for i in range(50, 53):  # past the parts entry 2 will have
        w.client.post("kv/put", {"key": b64(w.keys.chunk_key(2, i)), "value": b64(b"junk")})
        w.client.post("kv/put", {"key": b64(w.keys.snapdata_key(9, i)), "value": b64(b"x")})
    w.write([SaveMeta("b", "2")])
    assert w.stats.chunked == 2
    r = EtcdJournal(client_of(etcd_cluster), root)
    assert r.state.meta == {"a": "1", "b": "2"}
    w.write([SaveMeta("c", "3")])  # the third batch: a snapshot
    kvs, _, _ = w.client.range(w.keys.snapdata, prefix_end(w.keys.snapdata))
    assert kvs and all(kv.key.startswith(w.keys.snapdata_key(3, 0)[:-6]) for kv in kvs)
    assert EtcdJournal(client_of(etcd_cluster), root).state.meta == w.state.meta
    w.close()
    r.close()
