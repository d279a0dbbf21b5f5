"""Secure defaults (issue 15): loopback listeners, bounded messages, private secret files."""

from __future__ import annotations

import json
import os
import re
import shutil
import stat
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
import zenoh

from antfleet import router
from antfleet.cli import build_parser
from fleetbus import open_session
from schemas.common import MAX_PAYLOAD_BYTES
from schemas.fleet import MapMessage
from schemas.transport import SessionSettings
from tests.antfleet.test_deploy_configs import _load_gen_acl, _unit
from tests.procs import REPO, endpoint, free_port, spawn, stop, wait_port

DEPLOY = REPO / "deploy"
JSON5 = sorted(DEPLOY.rglob("*.json5"))
ALL_UNITS = sorted((DEPLOY / "systemd").glob("*.service"))
UNITS = [p for p in ALL_UNITS if "etcd" not in p.name]  # on Zenoh: etcd's own unit is not
FLEET = DEPLOY / "fleet.toml"
SHIPPED_ROUTER = DEPLOY / "zenoh" / "router.json5"
MIB = 1024 * 1024


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def _get(path: Path | str, key: str) -> object:
    return json.loads(zenoh.Config.from_file(str(path)).get_json(key))


@contextmanager
def _umask(mask: int) -> Iterator[None]:
    old = os.umask(mask)
    try:
        yield
    finally:
        os.umask(old)


# --- listen address ---------------------------------------------------------------------


def test_router_default_listen_is_loopback(capsys: pytest.CaptureFixture[str]) -> None:
    """`antfleet router --help` names a loopback default, and the code uses exactly it."""
    with pytest.raises(SystemExit):
        build_parser().parse_args(["router", "--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    assert f"else {router.DEFAULT_LISTEN}, this host only" in help_text
    assert router.is_loopback(router.DEFAULT_LISTEN)
    assert router.router_settings(None, None).listen == (router.DEFAULT_LISTEN,)
    args = build_parser().parse_args(["router"])
    assert args.listen is None and args.zenoh_config is None


def test_a_file_without_listen_endpoints_does_not_get_zenohs_wildcard(tmp_path: Path) -> None:
    """zenoh's router default is tcp/[::]:7447 (every interface): antfleet uses loopback."""
    assert not router.is_loopback(json.loads(zenoh.Config().get_json("listen/endpoints"))
                                  ["router"][0])
    bare = tmp_path / "bare.json5"
    bare.write_text('{ mode: "router" }\n')
    assert router.file_listen(str(bare)) is None
    assert router.router_settings(None, str(bare)).listen == (router.DEFAULT_LISTEN,)


def test_a_files_own_endpoints_and_an_explicit_listen_stand(tmp_path: Path) -> None:
    """The shipped file's loopback endpoint is used; --listen 0.0.0.0 works when asked, warned."""
    assert router.router_settings(None, str(SHIPPED_ROUTER)).listen == ("tcp/127.0.0.1:7447",)
    wide = router.router_settings(["tcp/0.0.0.0:7447"], str(SHIPPED_ROUTER))
    assert wide.listen == ("tcp/0.0.0.0:7447",)
    (warning,) = router.exposure_warnings(wide.listen, str(SHIPPED_ROUTER))
    assert "without TLS and access control" in warning
    assert router.exposure_warnings(["tcp/127.0.0.1:7447", "tcp/[::1]:7447"], None) == []


def test_the_mtls_acl_config_on_all_interfaces_is_not_warned_about(tmp_path: Path) -> None:
    """gen_acl's router on tls/0.0.0.0 (the multi-host recipe) passes without a warning."""
    assert _load_gen_acl().main([str(FLEET), "--certs", str(tmp_path / "certs"),
                                 "--out", str(tmp_path / "conf"),
                                 "--listen", "tls/0.0.0.0:7447"]) == 0
    conf = str(tmp_path / "conf" / "router.json5")
    assert router.router_settings(None, conf).listen == ("tls/0.0.0.0:7447",)
    assert router.exposure_warnings(["tls/0.0.0.0:7447"], conf) == []
    assert router.exposure_warnings(["tcp/0.0.0.0:7447"], conf) == [
        "tcp/0.0.0.0:7447 is reachable from other hosts without TLS: anyone who can dial it "
        "can drive the robots (see deploy/README.md, TLS + access control)"]


@pytest.mark.parametrize("host, local", [
    ("tcp/127.0.0.1:7447", True), ("tls/127.3.2.1:1", True), ("tcp/[::1]:7447", True),
    ("tcp/localhost:7447", True), ("tcp/0.0.0.0:7447", False), ("tcp/[::]:7447", False),
    ("tls/10.0.0.5:7447#iface=eth0", False), ("tls/site-a.example:7447", False)])
def test_is_loopback(host: str, local: bool) -> None:
    assert router.is_loopback(host) is local


def test_shipped_router_configs_listen_on_loopback(tmp_path: Path) -> None:
    """deploy/zenoh/router.json5, gen_acl's default and the systemd unit: 127.0.0.1."""
    assert _get(SHIPPED_ROUTER, "listen/endpoints") == ["tcp/127.0.0.1:7447"]
    assert _load_gen_acl().main([str(FLEET), "--certs", str(tmp_path / "c"),
                                 "--out", str(tmp_path / "o")]) == 0
    assert _get(tmp_path / "o" / "router.json5", "listen/endpoints") == ["tls/127.0.0.1:7447"]
    env = _unit(DEPLOY / "systemd" / "antfleet-router.service")["Service"]["Environment"]
    assert "ANTFLEET_LISTEN=tls/127.0.0.1:7447" in env
    assert "endpoint = \"tcp/127.0.0.1:7447\"" in FLEET.read_text()
    for path in [*JSON5, *ALL_UNITS, DEPLOY / "fleet.toml"]:
        # 0.0.0.0 only ever appears in comments that explain how to ask for it.
        code = [line for line in path.read_text().splitlines()
                if not line.lstrip().startswith(("//", "#"))]
        assert not any("0.0.0.0" in line for line in code), path.name


# --- multi-host recipe: mTLS + ACL ---------------------------------------------------------


@pytest.mark.parametrize("path", UNITS, ids=lambda p: p.name)
def test_units_default_to_mtls_identities(path: Path) -> None:
    """Every unit's default endpoint is tls/ and its Zenoh config a generated secure one."""
    env = dict(e.split("=", 1) for e in _unit(path)["Service"]["Environment"])
    endpoints = [v for k, v in env.items() if k in ("ANTFLEET_CONNECT", "ANTFLEET_LISTEN")]
    assert endpoints and all(e.startswith("tls/") for e in endpoints)
    (zenoh_conf,) = [v for k, v in env.items() if k.endswith("_ZENOH")]
    assert zenoh_conf.startswith("/etc/antfleet/secure/")
    assert "INSECURE" in path.read_text()  # the plain-TCP option is named as such


def test_compose_uses_mtls_and_acl_configs() -> None:
    """compose.yaml: every process connects over tls/ with a generated config; no plain TCP."""
    text = (DEPLOY / "compose.yaml").read_text()
    code = "\n".join(line for line in text.splitlines() if not line.lstrip().startswith("#"))
    connects = re.findall(r'"--connect", "([^"]+)"', code)
    assert len(connects) == 6 and all(c.startswith("tls/router-") for c in connects)
    configs = re.findall(r'"--zenoh-config", "([^"]+)"', code)
    assert len(configs) == 6 and all(c.startswith("/etc/antfleet/secure/") for c in configs)
    assert code.count('command: ["-c", "/etc/antfleet/secure/router.json5"]') == 2
    assert "tcp/" not in code and "./zenoh" not in code and "zenoh/router.json5" not in code


# --- max_message_size ---------------------------------------------------------------------


def test_the_bound_sits_a_bit_above_the_largest_message() -> None:
    """Above the map's 8 MiB limit (and every other message's), far below zenoh's 1 GiB."""
    largest = max(MapMessage.max_payload_bytes, MAX_PAYLOAD_BYTES)
    assert largest < router.MAX_MESSAGE_SIZE <= largest + 4 * MIB
    assert json.loads(zenoh.Config().get_json(router.MAX_MESSAGE_SIZE_PATH)) == 1024 * MIB


def test_every_json5_under_deploy_sets_max_message_size() -> None:
    """Each file zenoh accepts (it rejects unknown keys) and bounds reassembled messages."""
    assert {p.stem for p in JSON5} >= {"router", "agent", "client", "dispatcher", "recorder"}
    for path in JSON5:
        assert _get(path, router.MAX_MESSAGE_SIZE_PATH) == router.MAX_MESSAGE_SIZE, path.name
        assert "max_message_size" in path.read_text(), path.name  # set, not defaulted


@pytest.mark.parametrize("auth", ["tls", "usrpwd"])
def test_generated_configs_set_max_message_size(tmp_path: Path, auth: str) -> None:
    assert _load_gen_acl().main([str(FLEET), "--auth", auth, "--certs", str(tmp_path / "c"),
                                 "--out", str(tmp_path / "o")]) == 0
    paths = sorted((tmp_path / "o").glob("*.json5"))
    assert len(paths) == 9  # router, dispatcher, recorder, vda5050-bridge, client, 4 robots
    for path in paths:
        assert _get(path, router.MAX_MESSAGE_SIZE_PATH) == router.MAX_MESSAGE_SIZE, path.name


def test_the_embedded_router_bounds_messages_unless_the_file_says(tmp_path: Path) -> None:
    """No file, or a file that leaves zenoh's 1 GiB: antfleet's bound; a file's own value stands."""
    assert router.router_settings(None, None).extra == {
        router.MAX_MESSAGE_SIZE_PATH: router.MAX_MESSAGE_SIZE}
    own = tmp_path / "own.json5"
    own.write_text('{ mode: "router", transport: { link: { rx: { max_message_size: 5000000 } } } }')
    assert router.router_settings(None, str(own)).extra == {}
    assert router.router_settings(None, str(SHIPPED_ROUTER)).extra == {}


@pytest.mark.e2e
def test_the_shipped_router_carries_a_full_map_and_drops_larger(tmp_path: Path) -> None:
    """Through deploy/zenoh/router.json5: 8 MiB arrives, 10 MiB + 4 KiB is dropped by the router.

    The receiver keeps zenoh's 1 GiB bound, so the drop is the router's; the sender has
    shared memory off, which would carry a same-host payload around the bound.
    """
    port = free_port()
    proc = spawn(["router", "--listen", endpoint(port), "--zenoh-config", str(SHIPPED_ROUTER)],
                 tmp_path / "router.log")
    got: list[int] = []
    arrived = threading.Event()

    def on_sample(sample: zenoh.Sample) -> None:
        got.append(len(sample.payload.to_bytes()))
        arrived.set()

    def put_and_wait(session: zenoh.Session, size: int, wait_s: float) -> bool:
        arrived.clear()
        # BLOCK: under load the default (DROP) may shed a fragment of a large put.
        session.put("antfleet/bound/x", b"m" * size,
                    congestion_control=zenoh.CongestionControl.BLOCK)
        return arrived.wait(wait_s)

    try:
        wait_port(port)
        sender = SessionSettings(connect=(endpoint(port),),
                                 config_file=str(DEPLOY / "zenoh" / "agent.json5"),
                                 extra={"transport/shared_memory/enabled": False})
        with open_session(sender) as tx, \
                open_session(SessionSettings(connect=(endpoint(port),))) as rx:
            sub = rx.declare_subscriber("antfleet/bound/x", on_sample)
            deadline = time.monotonic() + 10
            while not put_and_wait(tx, 16, 0.2):  # the subscription has reached the sender
                assert time.monotonic() < deadline, "the router relays nothing"
            assert put_and_wait(tx, MapMessage.max_payload_bytes, 10.0)
            assert not put_and_wait(tx, router.MAX_MESSAGE_SIZE + 4096, 3.0)
            assert put_and_wait(tx, 1024, 10.0)  # the link survived the drop
            sub.undeclare()
        assert got[-2:] == [MapMessage.max_payload_bytes, 1024]
    finally:
        stop(proc)


# --- secret files -------------------------------------------------------------------------


@pytest.mark.parametrize("auth", ["tls", "usrpwd"])
def test_gen_acl_writes_private_files_even_under_umask_0(tmp_path: Path, auth: str) -> None:
    """OUT_DIR 0700, every file 0600 (passwords, ACL), whatever the umask; no temp files left."""
    out = tmp_path / "new" / "conf"
    with _umask(0):
        assert _load_gen_acl().main([str(FLEET), "--auth", auth, "--certs",
                                     str(tmp_path / "c"), "--out", str(out)]) == 0
    assert _mode(out) == 0o700
    files = sorted(out.iterdir())
    assert {p.name for p in files} >= {"router.json5", "robot-r1.json5"}
    assert (out / "credentials.txt").exists() is (auth == "usrpwd")
    assert {p.name: _mode(p) for p in files} == {p.name: 0o600 for p in files}


def test_gen_acl_replaces_an_existing_readable_secret(tmp_path: Path) -> None:
    """A leftover 0644 credentials.txt is replaced by a new 0600 file, not rewritten in place."""
    out = tmp_path / "conf"
    out.mkdir(mode=0o700)
    old = out / "credentials.txt"
    old.write_text("old:secret\n")
    old.chmod(0o644)
    inode = old.stat().st_ino
    assert _load_gen_acl().main([str(FLEET), "--auth", "usrpwd", "--out", str(out)]) == 0
    assert _mode(old) == 0o600 and old.stat().st_ino != inode
    assert "old:secret" not in old.read_text()


def test_write_private_never_opens_wider_than_0600(tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """The file is created by os.open with mode 0600 (O_EXCL), not chmod-ed afterwards."""
    gen_acl = _load_gen_acl()
    calls: list[tuple[int, int]] = []
    real_open = os.open

    def spy(path: str | os.PathLike[str], flags: int, mode: int = 0o777) -> int:
        calls.append((flags, mode))
        return real_open(path, flags, mode)

    monkeypatch.setattr(gen_acl.os, "open", spy)
    monkeypatch.setattr(gen_acl.os, "chmod", lambda *a: pytest.fail("chmod after writing"))
    gen_acl.write_private(tmp_path / "secret.txt", "pw\n")
    ((flags, mode),) = calls
    assert mode == 0o600 and flags & os.O_CREAT and flags & os.O_EXCL
    assert (tmp_path / "secret.txt").read_text() == "pw\n"


@pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl is not installed")
def test_gen_certs_keys_are_private(tmp_path: Path) -> None:
    """gen_certs.sh under umask 000: the directory 0700, every key (and cert) 0600."""
    out = tmp_path / "certs"
    out.mkdir()
    stale = out / "robot-r1.key"
    stale.write_text("stale")
    stale.chmod(0o644)  # an earlier key file of a wider mode is replaced, not reused
    os.chmod(out, 0o700)
    env = {**os.environ, "PYTHON": sys.executable}
    subprocess.run(["bash", "-c", 'umask 000 && exec bash "$0" "$1" "$2"',
                    str(DEPLOY / "secure" / "gen_certs.sh"), str(out / "sub"), str(FLEET)],
                   check=True, cwd=REPO, env=env, capture_output=True, timeout=120)
    subprocess.run(["bash", "-c", 'umask 000 && exec bash "$0" "$1" "$2"',
                    str(DEPLOY / "secure" / "gen_certs.sh"), str(out), str(FLEET)],
                   check=True, cwd=REPO, env=env, capture_output=True, timeout=120)
    for d in (out, out / "sub"):
        assert _mode(d) == 0o700
        keys = sorted(d.glob("*.key"))
        assert len(keys) == 13  # ca, router, dispatcher, recorder, vda5050-bridge, client,
        # 4 robots; etcd-ca, etcd, etcd-client
        assert {p.name: _mode(p) for p in d.iterdir() if p.is_file()} == {
            p.name: 0o600 for p in d.iterdir() if p.is_file()}
    assert "BEGIN PRIVATE KEY" in stale.read_text()
