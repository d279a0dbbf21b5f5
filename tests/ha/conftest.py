"""A real 3-member etcd cluster on free loopback ports, shared by the hot-standby tests,
and the certificates of the TLS ones.

One cluster for the session (start-up about 1-1.5 s idle, measured in
test_cluster_starts_healthy); tests keep apart under their own key prefix. A test that
kills a member restarts it before it ends. Without an etcd executable every test here
skips, saying how to get one (`make etcd`).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from antfleet.etcd_local import EtcdMissing, LocalCluster, etcd_exe
from tests.e2e.secure import gen_certs

CLUSTER_START_S = 60.0  # failure timeout only: three members elect a leader in about 1 s


def _cluster(base: Path) -> Iterator[LocalCluster]:
    try:
        etcd_exe()
    except EtcdMissing as exc:
        pytest.skip(str(exc))
    cluster = LocalCluster(base)
    cluster.start(timeout=CLUSTER_START_S)
    try:
        yield cluster
    finally:
        cluster.stop()


@pytest.fixture(scope="session")
def etcd_cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LocalCluster]:
    """Three etcd members on loopback for the whole session."""
    yield from _cluster(tmp_path_factory.mktemp("etcd"))


@pytest.fixture(scope="session")
def etcd_certs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """deploy/secure/gen_certs.sh's certificates: the etcd CA, member and client ones
    among them (about 2 s: openssl, and the fleet config read twice)."""
    try:
        etcd_exe()
    except EtcdMissing as exc:
        pytest.skip(str(exc))
    return gen_certs(tmp_path_factory.mktemp("tls") / "certs")
