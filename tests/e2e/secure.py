"""A real router enforcing the secure recipe: certificates from deploy/secure/gen_certs.sh,
the ACL and per-identity configs from deploy/secure/gen_acl.py, on tls/127.0.0.1."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from tests.procs import REPO, free_port, spawn, stop, wait_port


def gen_certs(out: Path, config: Path = REPO / "deploy/fleet.toml") -> Path:
    """deploy/secure/gen_certs.sh into `out` (returned) for the fleet `config`: the Zenoh
    identities, and the etcd CA, member and client certificates."""
    env = {**os.environ, "PYTHON": sys.executable}
    subprocess.run(["bash", str(REPO / "deploy/secure/gen_certs.sh"), str(out), str(config)],
                   check=True, cwd=REPO, env=env, capture_output=True, timeout=60)
    return out


def secure_files(tmp: Path, fleet_toml: str, endpoint: str) -> Path:
    """Write the fleet config (tmp/fleet.toml), certificates (tmp/certs) and per-identity
    configs for `endpoint` (tmp/conf, returned)."""
    config = tmp / "fleet.toml"
    config.write_text(fleet_toml)
    gen_certs(tmp / "certs", config)
    subprocess.run([sys.executable, str(REPO / "deploy/secure/gen_acl.py"), str(config),
                    "--certs", str(tmp / "certs"), "--out", str(tmp / "conf"),
                    "--listen", endpoint, "--connect", endpoint],
                   check=True, cwd=REPO, capture_output=True, timeout=60)
    return tmp / "conf"


@contextmanager
def secure_router(tmp: Path, fleet_toml: str) -> Iterator[str]:
    """`secure_files`, then `antfleet router` on them; yields its endpoint and stops it
    on exit."""
    port = free_port()
    endpoint = f"tls/127.0.0.1:{port}"
    conf = secure_files(tmp, fleet_toml, endpoint)
    # --listen equals the file's listen endpoint: `antfleet router` replaces the file's
    # listen/endpoints with its --listen value.
    proc = spawn(["router", "--listen", endpoint, "--zenoh-config",
                  str(conf / "router.json5")], tmp / "router.log")
    try:
        wait_port(port)
        yield endpoint
    finally:
        stop(proc)
