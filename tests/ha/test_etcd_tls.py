"""The journal over TLS: a real one-member etcd started with --cert-file, --key-file,
--client-cert-auth and --trusted-ca-file, certificates from deploy/secure/gen_certs.sh.

The right client certificate leads (a lease, the leader key) and writes fenced journal
entries; a client without one, with a Zenoh identity's certificate (another CA), or
trusting the wrong CA is refused at once, naming what to change. With etcd's users on,
only the dispatcher's user with its password gets in, and only under its prefix.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from antfleet.cli import build_parser, main
from antfleet.etcd_args import security_argv
from antfleet.etcd_local import LocalCluster, MemberTls
from antfleet.launcher import FleetProcesses, LaunchPlan
from dispatcher.etcd_client import (
    EtcdAuthError,
    EtcdClient,
    EtcdTlsError,
    EtcdUnavailable,
    b64,
    parse_etcd_url,
    prefix_end,
    put_op,
)
from dispatcher.etcd_journal import EtcdJournal, Fence, JournalKeys
from dispatcher.etcd_security import EtcdSecurity, load_security
from dispatcher.journal import SaveMeta
from dispatcher.leader import Lease, campaign, read_holder
from schemas.config import default_fleet
from tests.ha.helpers import fresh_root

START_S = 60.0  # failure timeout: one member is healthy in well under a second idle
REFUSED_S = 1.0  # a refused handshake fails at once, not after the 6 s failover retries


@pytest.fixture(scope="module")
def certs(etcd_certs: Path) -> Path:
    return etcd_certs


def _member(base: Path, certs: Path, *extra: str) -> Iterator[LocalCluster]:
    cluster = LocalCluster(base, n=1, tls=MemberTls.from_certs(certs), extra=extra)
    cluster.start(timeout=START_S)
    try:
        yield cluster
    finally:
        cluster.stop()


@pytest.fixture(scope="module")
def tls_member(certs: Path, tmp_path_factory: pytest.TempPathFactory
               ) -> Iterator[LocalCluster]:
    yield from _member(tmp_path_factory.mktemp("etcd-tls"), certs)


def _dispatcher_tls(certs: Path) -> EtcdSecurity:
    return load_security(True, ca=str(certs / "etcd-ca.pem"), cert=str(certs / "etcd-client.pem"),
                         key=str(certs / "etcd-client.key"))


def _client(cluster: LocalCluster, security: EtcdSecurity, retry_s: float = 6.0) -> EtcdClient:
    return EtcdClient(parse_etcd_url(cluster.url).endpoints, retry_s=retry_s, security=security)


@contextmanager
def _lead_and_write(cluster: LocalCluster, security: EtcdSecurity, root: str
                    ) -> Iterator[int]:
    """Campaign on a lease, write two fenced batches, read them back; the epoch, while
    the lease is held."""
    client = _client(cluster, security)
    lease = Lease(lambda: _client(cluster, security))
    journal = EtcdJournal(client, root)
    try:
        lease.grant()
        keys = JournalKeys(root)
        epoch = campaign(client, keys.leader, lease, "tls-test")
        assert epoch is not None
        journal.fence = Fence(keys.leader, epoch)
        journal.write([SaveMeta("a", "1")])
        journal.write([SaveMeta("b", "2")])
        again = EtcdJournal(_client(cluster, security), root)
        assert (again.seq, again.state.meta) == (2, {"a": "1", "b": "2"})
        again.close()
        holder = read_holder(client, keys.leader)
        assert holder is not None and (holder.name, holder.epoch) == ("tls-test", epoch)
        yield epoch
    finally:
        lease.close()
        journal.close()


def _refused(client: EtcdClient, error: type[Exception], match: str) -> None:
    t0 = time.monotonic()
    with pytest.raises(error, match=match):
        client.range("anything")
    took = time.monotonic() - t0
    client.close()
    assert took < REFUSED_S, f"refused after {took:.2f} s"


def test_the_right_certificate_leads_and_writes_others_are_refused(
        tls_member: LocalCluster, certs: Path) -> None:
    """etcd-client.pem leads and writes; no certificate, a robot's (the Zenoh CA's) and the
    wrong CA are refused in the handshake, each saying what to change; plain HTTP gets
    the etcds:// hint."""
    assert tls_member.url.startswith("etcds://127.0.0.1:")
    root = fresh_root()
    with _lead_and_write(tls_member, _dispatcher_tls(certs), root) as epoch:
        _others_refused(tls_member, certs)
        c = _client(tls_member, _dispatcher_tls(certs))
        holder = read_holder(c, JournalKeys(root).leader)
        c.close()
    assert holder is not None and holder.epoch == epoch  # nobody else got in meanwhile


def _others_refused(tls_member: LocalCluster, certs: Path) -> None:
    ca = str(certs / "etcd-ca.pem")
    _refused(_client(tls_member, load_security(True, ca=ca)), EtcdTlsError,
             "want a client certificate signed by their CA: --etcd-cert")
    robot = load_security(True, ca=ca, cert=str(certs / "robot-r1.pem"),
                          key=str(certs / "robot-r1.key"))
    _refused(_client(tls_member, robot), EtcdTlsError, "want a client certificate")
    wrong_ca = load_security(True, ca=str(certs / "ca.pem"), cert=str(certs / "etcd-client.pem"),
                             key=str(certs / "etcd-client.key"))
    _refused(_client(tls_member, wrong_ca), EtcdTlsError, "not signed by --etcd-ca")
    with pytest.raises(EtcdUnavailable, match="etcds://"):
        _client(tls_member, EtcdSecurity(), retry_s=0.3).range("anything")


def _enable_auth(cluster: LocalCluster, certs: Path, prefix: str, password: str) -> None:
    """root, and a user `dispatcher` with read-write on `prefix` only; then auth on."""
    c = _client(cluster, _dispatcher_tls(certs))
    try:
        for path, body in (
                ("auth/user/add", {"name": "root", "password": "root-pw"}),
                ("auth/user/grant", {"user": "root", "role": "root"}),
                ("auth/role/add", {"name": "antfleet"}),
                ("auth/role/grant", {"name": "antfleet", "perm": {
                    "permType": "READWRITE", "key": b64(prefix),
                    "range_end": b64(prefix_end(prefix))}}),
                ("auth/user/add", {"name": "dispatcher", "password": password}),
                ("auth/user/grant", {"user": "dispatcher", "role": "antfleet"}),
                ("auth/enable", {})):
            c.post(path, body)
    finally:
        c.close()


@pytest.fixture
def auth_member(certs: Path, tmp_path: Path) -> Iterator[LocalCluster]:
    # A cheap bcrypt (the test authenticates a few times) and tokens forgotten after 1 s
    # unused, so the client's renewal of an expired token runs.
    yield from _member(tmp_path, certs, "--bcrypt-cost", "4", "--auth-token-ttl", "1")


def test_with_etcd_users_only_the_dispatchers_user_writes_and_only_its_prefix(
        auth_member: LocalCluster, certs: Path, tmp_path: Path) -> None:
    """--etcd-user with its password file leads and writes under its prefix (its token
    renewed after etcd forgot it); outside it, with a wrong password, or without a user,
    etcd refuses, and the error names the option."""
    root = fresh_root()
    _enable_auth(auth_member, certs, root.split("/")[0] + "/", "s3cret")
    pw = tmp_path / "pw"
    pw.write_text("s3cret\n")
    pw.chmod(0o600)
    tls = [str(certs / n) for n in ("etcd-ca.pem", "etcd-client.pem", "etcd-client.key")]
    user = load_security(True, *tls, user="dispatcher", password_file=str(pw))
    assert "s3cret" not in repr(user)
    with _lead_and_write(auth_member, user, root):
        pass
    c = _client(auth_member, user)
    c.range(JournalKeys(root).leader)
    time.sleep(2.5)  # the token is forgotten: unused for over --auth-token-ttl
    c.range(JournalKeys(root).leader)
    assert c.authentications == 2
    with pytest.raises(EtcdAuthError, match="read-write role on the journal's prefix"):
        c.post("kv/put", put_op("elsewhere/key", b"x")["request_put"])
    c.close()
    pw.write_text("wrong\n")
    with pytest.raises(EtcdAuthError, match="refused --etcd-user 'dispatcher': .*invalid "
                                            "user ID or password"):
        _client(auth_member, load_security(True, *tls, user="dispatcher",
                                           password_file=str(pw))).range("x")
    with pytest.raises(EtcdAuthError, match="give --etcd-user and --etcd-password-file"):
        _client(auth_member, _dispatcher_tls(certs)).range("x")


def _refused_cli(argv: list[str], match: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 1, argv
    err = capsys.readouterr().err
    assert match in err, err


def test_bad_tls_options_are_refused_naming_the_option(
        certs: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`antfleet dispatcher` and `up --ha` refuse a wrong or missing TLS option before
    anything starts, saying which and why."""
    tls = "etcds://127.0.0.1:2379/antfleet"
    ca, cert, key = (str(certs / n) for n in ("etcd-ca.pem", "etcd-client.pem",
                                               "etcd-client.key"))
    junk = tmp_path / "junk.pem"
    junk.write_text("not a certificate\n")
    pw = tmp_path / "pw"
    pw.write_text("s3cret\n")
    pw.chmod(0o644)
    d = ["dispatcher", "--journal"]
    for argv, match in (
            ([*d, tls], "etcds:// needs --etcd-ca FILE"),
            ([*d, "etcd://127.0.0.1:2379/x", "--etcd-ca", ca], "--etcd-ca: only with a TLS"),
            ([*d, str(tmp_path / "j.db"), "--etcd-ca", ca], "only with an etcds:// journal"),
            ([*d, tls, "--etcd-ca", str(tmp_path / "nope.pem")], "nope.pem: no such file"),
            ([*d, tls, "--etcd-ca", str(junk)], "junk.pem: not a PEM CA certificate"),
            ([*d, tls, "--etcd-ca", ca, "--etcd-cert", cert],
             "--etcd-cert and --etcd-key go together (got only --etcd-cert)"),
            ([*d, tls, "--etcd-ca", ca, "--etcd-cert", cert, "--etcd-key",
              str(certs / "robot-r1.key")], "the key does not belong to the certificate"),
            ([*d, tls, "--etcd-ca", ca, "--etcd-user", "dispatcher"],
             "--etcd-user and --etcd-password-file go together"),
            ([*d, tls, "--etcd-ca", ca, "--etcd-user", "d", "--etcd-password-file", str(pw)],
             "open to group or others (mode 0644); chmod 600 it"),
            (["up", "--ha", "2", "--etcd", tls, "--etcd-cert", cert, "--etcd-key", key],
             "etcds:// needs --etcd-ca FILE"),
            (["up", "--etcd-tls", str(certs)], "--etcd-tls: options of --ha N; give --ha too"),
            (["up", "--ha", "2", "--etcd-tls", str(tmp_path)],
             "no etcd-ca.pem, etcd.pem, etcd.key, etcd-client.pem, etcd-client.key"),
            (["up", "--ha", "2", "--etcd-ca", ca], "for the cluster --etcd names"),
            (["up", "--ha", "2", "--etcd", tls, "--etcd-tls", str(certs)],
             "--etcd-tls makes up's own cluster serve TLS")):
        _refused_cli(argv, match, capsys)
    pw.chmod(0o600)
    pw.write_text("")
    _refused_cli([*d, tls, "--etcd-ca", ca, "--etcd-user", "d", "--etcd-password-file",
                  str(pw)], "the password must be its first line", capsys)


def test_up_ha_etcd_tls_plans_tls_members_and_dispatchers_with_the_client_certificate(
        certs: Path, tmp_path: Path) -> None:
    """`up --ha 2 --etcd-tls DIR`: members on https with client certificates required, dying
    with up; dispatchers on etcds:// presenting etcd-client.pem. With --etcd, the options
    given reach the dispatchers, paths made absolute."""
    cfg = default_fleet(1)
    plan = LaunchPlan(config=cfg, config_path=tmp_path / "fleet.json", run_dir=tmp_path,
                      endpoint="tcp/127.0.0.1:1", embedded_router=True, ha=2, etcd_tls=certs)
    fleet = FleetProcesses(plan)
    specs = {c.name: c for c in fleet.specs()}
    member = specs["etcd-1"]
    assert member.death_signal == signal.SIGKILL and member.program is not None
    assert "--client-cert-auth" in member.program and "--peer-client-cert-auth" in member.program
    assert member.program[member.program.index("--listen-client-urls") + 1].startswith("https://")
    assert fleet.journal_url is not None and fleet.journal_url.startswith("etcds://")
    args = specs["dispatcher-2"].args
    assert args[args.index("--journal") + 1] == fleet.journal_url
    assert args[args.index("--etcd-cert") + 1] == str(certs.absolute() / "etcd-client.pem")
    assert specs["dispatcher"].death_signal is None  # a Python child guards itself
    parsed = build_parser().parse_args(["up", "--ha", "2", "--etcd", "etcds://h:1/p",
                                        "--etcd-ca", "rel/ca.pem", "--etcd-user", "u",
                                        "--etcd-password-file", "pw"])
    assert security_argv(parsed) == ["--etcd-ca", str(Path("rel/ca.pem").absolute()),
                                     "--etcd-user", "u", "--etcd-password-file",
                                     str(Path("pw").absolute())]
