"""A local etcd cluster on free loopback ports: `antfleet up --ha`, the tests, the benchmark.

Debian's `etcd-server` (3.4 here; `make etcd` installs it). Each member gets a client
and a peer port on 127.0.0.1 and its own data directory; the cluster token is random,
so a member of an earlier cluster that still runs can never join this one. Members are
stopped one at a time: stopped together, each waits about 7 s for the others' votes
(measured), one at a time the three stop in 0.3 s.

A member is SIGKILLed by the kernel when the process that started it dies
(`antfleet.orphan.die_with_parent`), so a SIGKILLed `up` or pytest leaves no etcd behind.
SIGKILL, not SIGTERM: etcd's leader answers SIGTERM by handing its leadership over and
waits up to its request timeout (5 s + 2 election timeouts, 7 s measured) for followers
that are stopping too; and etcd is built to survive a kill (every commit is in its
fsynced WAL before it is acknowledged), which tests/ha already do to it on purpose.

With `MemberTls` (certificates as `deploy/secure/gen_certs.sh` makes them) the members
serve clients and each other over TLS and want a client certificate signed by their CA
(`--client-cert-auth`, `--peer-client-cert-auth`): the journal URL is then etcds://.
"""

from __future__ import annotations

import secrets
import shutil
import signal
import socket
import ssl
import subprocess
import time
import urllib.request
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from antfleet.orphan import die_with_parent

ETCD_PATHS = ("/usr/bin/etcd", "/usr/local/bin/etcd")
HEALTH_TIMEOUT_S = 0.5  # one /health probe; loopback answers in milliseconds
PARENT_GONE = signal.SIGKILL  # what a member gets when its parent dies (module docstring)
MEMBER_STOP_S = 10.0  # SIGTERM, then this long before SIGKILL


class EtcdMissing(Exception):
    """No etcd executable to start (the message says how to get one)."""


class EtcdStartError(Exception):
    """A member exited, or the cluster was not healthy in time (names the log)."""


def etcd_exe() -> str:
    exe = shutil.which("etcd") or next((p for p in ETCD_PATHS if Path(p).exists()), None)
    if exe is None:
        raise EtcdMissing("no etcd executable: `make etcd` (Debian's etcd-server, as root), "
                          "or apt-get install etcd-server; or name a running cluster")
    return exe


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass(frozen=True)
class MemberTls:
    """The members' TLS: their certificate (server and peer) and the CA they trust."""

    ca: Path
    cert: Path
    key: Path

    @classmethod
    def from_certs(cls, certs: Path) -> MemberTls:
        """gen_certs.sh's files in `certs`: etcd-ca.pem, etcd.pem, etcd.key."""
        d = certs.absolute()
        return cls(d / "etcd-ca.pem", d / "etcd.pem", d / "etcd.key")

    def argv(self) -> list[str]:
        files = ["--cert-file", str(self.cert), "--key-file", str(self.key),
                 "--trusted-ca-file", str(self.ca)]
        peer = ["--peer-cert-file", str(self.cert), "--peer-key-file", str(self.key),
                "--peer-trusted-ca-file", str(self.ca)]
        return [*files, "--client-cert-auth", *peer, "--peer-client-cert-auth"]

    def probe_context(self) -> ssl.SSLContext:
        """For /health: the member's own certificate is a client one too (peers use it)."""
        ctx = ssl.create_default_context(cafile=str(self.ca))
        ctx.load_cert_chain(str(self.cert), str(self.key))
        return ctx


@dataclass(frozen=True)
class Member:
    name: str
    client_port: int
    peer_port: int
    data_dir: Path
    tls: MemberTls | None = None

    @property
    def scheme(self) -> str:
        return "https" if self.tls else "http"

    @property
    def client_url(self) -> str:
        return f"{self.scheme}://127.0.0.1:{self.client_port}"

    @property
    def peer_url(self) -> str:
        return f"{self.scheme}://127.0.0.1:{self.peer_port}"

    @property
    def endpoint(self) -> str:
        return f"127.0.0.1:{self.client_port}"


def plan_members(base: Path, n: int = 3, tls: MemberTls | None = None) -> list[Member]:
    """`n` members with free loopback ports and data directories under `base`."""
    return [Member(f"etcd-{i + 1}", _free_port(), _free_port(), base / f"etcd-{i + 1}", tls)
            for i in range(n)]


def member_argv(exe: str, member: Member, cluster: list[Member], token: str,
                extra: Sequence[str] = ()) -> list[str]:
    """The command line of one member of `cluster` (a new cluster, `token` its own);
    `extra`: more etcd flags."""
    initial = ",".join(f"{m.name}={m.peer_url}" for m in cluster)
    return [exe, "--name", member.name, "--data-dir", str(member.data_dir),
            "--listen-client-urls", member.client_url,
            "--advertise-client-urls", member.client_url,
            "--listen-peer-urls", member.peer_url,
            "--initial-advertise-peer-urls", member.peer_url,
            "--initial-cluster", initial, "--initial-cluster-state", "new",
            "--initial-cluster-token", token, "--logger", "zap", "--log-level", "error",
            *(member.tls.argv() if member.tls else ()), *extra]


def journal_url(members: list[Member], prefix: str = "antfleet") -> str:
    """The dispatcher's `--journal` for this cluster (etcds:// when it serves TLS)."""
    scheme = "etcds://" if members and members[0].tls else "etcd://"
    return scheme + ",".join(m.endpoint for m in members) + "/" + prefix


def healthy(member: Member) -> bool:
    """The member answers /health with a leader elected (etcd's own definition)."""
    ctx = member.tls.probe_context() if member.tls else None
    try:
        with urllib.request.urlopen(member.client_url + "/health", timeout=HEALTH_TIMEOUT_S,
                                    context=ctx) as r:
            return b'"health":"true"' in r.read(256)
    except OSError:
        return False


def wait_healthy(members: list[Member], timeout: float,
                 running: Callable[[Member], bool]) -> float:
    """Until every member is healthy; returns the seconds it took. EtcdStartError when
    one is not `running` any more or `timeout` passes."""
    t0 = time.monotonic()
    waiting = list(members)
    while waiting:
        for m in [m for m in waiting if not running(m)]:
            raise EtcdStartError(f"etcd member {m.name} exited at start; see its log")
        waiting = [m for m in waiting if not healthy(m)]
        if waiting and time.monotonic() - t0 > timeout:
            raise EtcdStartError(f"etcd members {[m.name for m in waiting]} not healthy "
                                 f"within {timeout:g} s")
        if waiting:
            time.sleep(0.05)
    return time.monotonic() - t0


class LocalCluster:
    """An etcd cluster of `n` members as child processes (tests and benchmarks); `tls`:
    over TLS, client certificates required; `extra`: more flags for every member."""

    def __init__(self, base: Path, n: int = 3, tls: MemberTls | None = None,
                 extra: Sequence[str] = ()) -> None:
        self.base = base
        self.extra = tuple(extra)
        self.members = plan_members(base, n, tls)
        self.token = secrets.token_hex(6)
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self._logs: dict[str, IO[bytes]] = {}
        self.start_s = float("nan")

    @property
    def url(self) -> str:
        return journal_url(self.members)

    def log_path(self, m: Member) -> Path:
        return self.base / f"{m.name}.log"

    def start(self, timeout: float = 60.0) -> float:
        """Start every member and wait until all are healthy; returns the seconds."""
        exe = etcd_exe()
        self.base.mkdir(parents=True, exist_ok=True)
        t0 = time.monotonic()
        for m in self.members:
            self._spawn(exe, m)
        try:
            wait_healthy(self.members, timeout, self.running)
        except BaseException:
            self.stop()
            raise
        self.start_s = time.monotonic() - t0
        return self.start_s

    def _spawn(self, exe: str, m: Member) -> None:
        log = self._logs[m.name] = open(self.log_path(m), "ab")  # noqa: SIM115 - closed in stop
        argv = member_argv(exe, m, self.members, self.token, self.extra)
        # die_with_parent: see the module docstring (spawn from the main thread).
        self.procs[m.name] = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT,
                                              preexec_fn=die_with_parent(PARENT_GONE))

    def running(self, m: Member) -> bool:
        p = self.procs.get(m.name)
        return p is not None and p.poll() is None

    def kill(self, m: Member) -> None:
        """SIGKILL one member (a fault); `restart` brings it back with its data."""
        p = self.procs[m.name]
        p.kill()
        p.wait(MEMBER_STOP_S)

    def restart(self, m: Member, timeout: float = 60.0) -> None:
        """Start a killed member again on its data directory, and wait until healthy."""
        self._logs[m.name].close()
        self._spawn(etcd_exe(), m)
        wait_healthy([m], timeout, self.running)

    def stop(self) -> None:
        """SIGTERM each member in turn (see the module docstring), SIGKILL if it hangs."""
        for m in self.members:
            p = self.procs.get(m.name)
            if p is not None and p.poll() is None:
                p.send_signal(signal.SIGTERM)
                try:
                    p.wait(MEMBER_STOP_S)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(MEMBER_STOP_S)
        for log in self._logs.values():
            log.close()


__all__ = ["PARENT_GONE", "EtcdMissing", "EtcdStartError", "LocalCluster", "Member", "MemberTls",
           "etcd_exe", "healthy", "journal_url", "member_argv", "plan_members", "wait_healthy"]
