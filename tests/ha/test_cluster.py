"""The local etcd cluster the hot-standby tests and `up --ha` start."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest

from antfleet.etcd_local import EtcdMissing, LocalCluster, etcd_exe, healthy


def test_cluster_starts_healthy_and_stops_cleanly(tmp_path: Path) -> None:
    """Three members on free loopback ports are healthy, then all stop (no SIGKILL)."""
    try:
        etcd_exe()
    except EtcdMissing as exc:
        pytest.skip(str(exc))
    cluster = LocalCluster(tmp_path)
    took = cluster.start(timeout=60.0)
    print(f"3-member etcd cluster healthy in {took:.2f} s")
    try:
        assert all(healthy(m) for m in cluster.members)
        assert len({m.client_port for m in cluster.members} |
                   {m.peer_port for m in cluster.members}) == 6
    finally:
        t0 = time.monotonic()
        cluster.stop()
        print(f"stopped in {time.monotonic() - t0:.2f} s")
    # etcd handles SIGTERM (closes its stores) and then re-raises it on itself: -15 is its
    # clean exit; a member that hung would have been SIGKILLed (-9).
    codes = {n: p.returncode for n, p in cluster.procs.items()}
    assert set(codes.values()) <= {0, -signal.SIGTERM}, codes
