"""Run a whole fleet on one machine: router, dispatcher, recorder and agents as child processes.

Children are started in dependency order and stopped in reverse with SIGINT
(agents first, the recorder after the dispatcher so it logs the shutdown, the
router last), so the MCAP is finalised and the journal flushed.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from antfleet.acl import VDA5050_BRIDGE
from antfleet.orphan import child_env, die_with_parent
from schemas.config import FleetConfig


class LaunchError(Exception):
    """A child could not be started or the router did not come up."""


@dataclass
class Child:
    name: str
    args: list[str]
    log_path: Path
    proc: subprocess.Popen[bytes] | None = None
    log: IO[bytes] | None = None
    expected_exit: bool = False
    program: list[str] | None = None  # None: `python -m antfleet ARGS`; else this argv
    # The signal a `program` child gets from the kernel when this process dies (None: it
    # is not asked for; antfleet.orphan.die_with_parent). A `python -m antfleet` child
    # guards itself (antfleet.orphan.guard_parent).
    death_signal: int | None = None

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None


@dataclass
class LaunchPlan:
    """What `antfleet up` starts."""

    config: FleetConfig
    config_path: Path
    run_dir: Path
    endpoint: str
    embedded_router: bool
    record: Path | None = None
    epoch: float = field(default_factory=time.time)
    zenoh_config: str | None = None
    # A directory of per-identity configs as deploy/secure/gen_acl.py writes them
    # (router.json5, dispatcher.json5, recorder.json5, robot-<id>.json5): each child
    # then connects with its own credentials.
    zenoh_config_dir: Path | None = None
    agent_faults: dict[str, str] = field(default_factory=dict)
    # `antfleet live` on this HOST:PORT, or None. It reads all the recorder reads, so it
    # connects with the recorder's identity; like an agent, its death does not stop the fleet.
    live: str | None = None
    # `up --vda5050`: the robots are VDA 5050 agents behind `antfleet vda5050-bridge` on
    # this broker (mqtt://HOST:PORT); `vda5050_broker` also starts one on it: "mosquitto"
    # (Debian's) or "amqtt" (pip's, through `antfleet mqtt-broker`); None: it runs already.
    vda5050: str | None = None
    vda5050_broker: str | None = None
    # `up --ha N`: N dispatchers on an etcd journal (one leads, the others stand by);
    # `etcd` is that journal (etcd://HOST:PORT[,...]/PREFIX), or None to start a local
    # cluster of ETCD_MEMBERS on free loopback ports (`antfleet.etcd_local`).
    ha: int = 0
    etcd: str | None = None
    # The dispatchers' etcd TLS options for `etcd` (--etcd-ca ... as `antfleet dispatcher`
    # takes them); or `etcd_tls`, gen_certs.sh's directory: the local cluster then serves
    # TLS with its etcd.pem and the dispatchers present its etcd-client.pem.
    etcd_args: list[str] = field(default_factory=list)
    etcd_tls: Path | None = None


ETCD_MEMBERS = 3


BROKERS = ("mosquitto", "amqtt")


def mosquitto_exe() -> str | None:
    import shutil

    return shutil.which("mosquitto") or next(
        (p for p in ("/usr/sbin/mosquitto",) if Path(p).exists()), None)


def pick_broker(kind: str) -> str:
    """The broker `up --vda5050` starts for `kind` ("auto": mosquitto when installed, else
    amqtt), or LaunchError naming the way out."""
    from vda5050_bridge.broker import amqtt_available

    if kind not in ("auto", *BROKERS):
        raise LaunchError(f"--vda5050-broker {kind!r} is not auto, mosquitto or amqtt")
    if kind in ("auto", "mosquitto") and mosquitto_exe() is not None:
        return "mosquitto"
    if kind in ("auto", "amqtt") and amqtt_available():
        return "amqtt"
    if kind == "mosquitto":
        raise LaunchError("up --vda5050: mosquitto is not installed (apt-get install "
                          "mosquitto, or `make broker`)")
    raise LaunchError("up --vda5050: no MQTT broker to start: neither mosquitto (apt-get "
                      "install mosquitto) nor amqtt (pip install amqtt) is installed; or "
                      "pass --vda5050 mqtt://HOST:PORT of a running broker")


def broker_child(kind: str, run_dir: Path, port: int) -> Child:
    """The broker on loopback `port`, nothing persisted (a restart has no retained state)."""
    log = run_dir / "broker.log"
    if kind == "amqtt":  # our own command: it guards its parent and stops in order
        return Child("broker", ["mqtt-broker", "--listen", f"127.0.0.1:{port}"], log)
    exe = mosquitto_exe()
    if exe is None:
        raise LaunchError("up --vda5050: mosquitto is not installed")
    conf = run_dir / "mosquitto.conf"
    conf.write_text(f"listener {port} 127.0.0.1\nallow_anonymous true\npersistence false\n")
    # Not a Python child, so no antfleet.orphan guard of its own: the kernel stops it
    # (SIGTERM, its orderly stop) if up dies without stopping it.
    return Child("broker", [], log, program=[exe, "-c", str(conf)],
                 death_signal=signal.SIGTERM)


def free_tcp_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


STREAM_PROTOCOLS = ("tcp/", "tls/")  # Zenoh links over a TCP socket: a port to probe


def port_of(endpoint: str) -> tuple[str, int] | None:
    """(host, port) of a TCP or TLS endpoint (`tls/127.0.0.1:7447`, its `?...`/`#...`
    options dropped); None for the others (udp, quic, unixsock, ...)."""
    if not endpoint.startswith(STREAM_PROTOCOLS):
        return None
    address = endpoint[4:].split("?")[0].split("#")[0]
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        return None
    return host.strip("[]"), int(port)


def listening(endpoint: str) -> bool:
    """Something accepts TCP connections at `endpoint` (a TLS one too: it is TCP below;
    other protocols: assume so)."""
    hp = port_of(endpoint)
    if hp is None:
        return True
    with socket.socket(socket.AF_INET6 if ":" in hp[0] else socket.AF_INET) as s:
        s.settimeout(1.0)
        return s.connect_ex(hp) == 0


def check_port_free(endpoint: str) -> None:
    """Refuse to start a router where another one (or anything else) already listens.

    Two routers cannot share a port; before this check, the second `up` lost its
    router and its dispatcher and agents joined the first fleet."""
    hp = port_of(endpoint)
    if hp is None:
        return
    taken = listening(endpoint)
    if not taken:
        with socket.socket(socket.AF_INET6 if ":" in hp[0] else socket.AF_INET) as s:
            # SO_REUSEADDR as the router sets it: a port only in TIME_WAIT counts as free.
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind(hp)
            except OSError:
                taken = True
    if taken:
        raise LaunchError(
            f"{endpoint} is already in use (another `antfleet up`?): join that fleet's router "
            f"with --connect {endpoint}, or start a second fleet with another --listen "
            f"(e.g. --listen tcp/127.0.0.1:{hp[1] + 1}) and --fleet")


class FleetProcesses:
    """The running children of one fleet."""

    def __init__(self, plan: LaunchPlan) -> None:
        self.plan = plan
        self.children: list[Child] = []
        self.etcd_members: list[Any] = []  # antfleet.etcd_local.Member, when up starts etcd
        self.journal_url: str | None = None  # the dispatchers' etcd journal, with --ha

    def zenoh_config_for(self, identity: str) -> str | None:
        """The config file a child with `identity` uses (a per-identity file wins)."""
        if self.plan.zenoh_config_dir is not None:
            path = self.plan.zenoh_config_dir / f"{identity}.json5"
            if not path.exists():
                raise LaunchError(f"--zenoh-config-dir: {path} is missing")
            return str(path)
        return self.plan.zenoh_config

    def _bus(self, identity: str) -> list[str]:
        out = ["--connect", self.plan.endpoint]
        conf = self.zenoh_config_for(identity)
        if conf:
            out += ["--zenoh-config", conf]
        return out

    def _clock(self) -> list[str]:
        return ["--epoch", repr(self.plan.epoch), "--speed", repr(self.plan.config.speed)]

    def specs(self) -> list[Child]:
        p, cfg, logs = self.plan, str(self.plan.config_path), self.plan.run_dir
        out: list[Child] = []
        if p.embedded_router:
            router = ["router", "--listen", p.endpoint]
            conf = self.zenoh_config_for("router")
            out.append(Child("router", router + (["--zenoh-config", conf] if conf else []),
                             logs / "router.log"))
        if p.record is not None:
            out.append(Child("recorder", ["record", "--out", str(p.record), "--config", cfg,
                                          *self._bus("recorder"), *self._clock()],
                             logs / "recorder.log"))
        if p.live is not None:  # as the recorder: hears the fleet from its first message
            out.append(Child("live", ["live", "--listen", p.live, "--config", cfg,
                                      *self._bus("recorder")], logs / "live.log"))
        out += self._dispatchers(cfg)
        if p.vda5050 is not None:
            if p.vda5050_broker is not None:
                where = port_of(p.vda5050.replace("mqtt://", "tcp/"))
                assert where is not None
                out.append(broker_child(p.vda5050_broker, logs, where[1]))
            out.append(Child("vda5050-bridge", ["vda5050-bridge", "--broker", p.vda5050,
                                                "--config", cfg, *self._bus(VDA5050_BRIDGE),
                                                *self._clock()], logs / "bridge.log"))
        for r in p.config.robots:
            if p.vda5050 is not None:
                out.append(Child(r.robot_id, ["agent", "--vda5050", p.vda5050, "--id",
                                              r.robot_id, "--config", cfg, *self._clock()],
                                 logs / f"agent-{r.robot_id}.log"))
                continue
            args = ["agent", "--id", r.robot_id, "--config", cfg,
                    *self._bus(f"robot-{r.robot_id}"), *self._clock()]
            if r.robot_id in p.agent_faults:
                args += ["--faults", p.agent_faults[r.robot_id]]
            out.append(Child(r.robot_id, args, logs / f"agent-{r.robot_id}.log"))
        return out

    def _dispatchers(self, cfg: str) -> list[Child]:
        """The dispatcher (SQLite journal), or `ha` of them on etcd after its members."""
        p, logs = self.plan, self.plan.run_dir
        args = ["dispatcher", "--config", cfg, *self._bus("dispatcher"), *self._clock()]
        if not p.ha:
            return [Child("dispatcher", [*args, "--journal", str(logs / "journal.db")],
                          logs / "dispatcher.log")]
        out: list[Child] = []
        url, security = p.etcd, p.etcd_args
        if url is None:
            out += self._etcd_members()
            url = self.journal_url
            if p.etcd_tls is not None:
                from antfleet.etcd_args import certs_dir_argv

                security = certs_dir_argv(p.etcd_tls)
        self.journal_url = url
        assert url is not None
        for i in range(p.ha):
            name = "dispatcher" if i == 0 else f"dispatcher-{i + 1}"
            out.append(Child(name, [*args, "--journal", url, "--standby", *security],
                             logs / f"{name}.log"))
        return out

    def _etcd_members(self) -> list[Child]:
        """ETCD_MEMBERS members of a new local cluster (over TLS with `etcd_tls`)."""
        from antfleet.etcd_local import (
            PARENT_GONE,
            EtcdMissing,
            MemberTls,
            etcd_exe,
            journal_url,
            member_argv,
            plan_members,
        )

        p, logs = self.plan, self.plan.run_dir
        try:
            exe = etcd_exe()
        except EtcdMissing as exc:
            raise LaunchError(f"up --ha: {exc}") from None
        tls = MemberTls.from_certs(p.etcd_tls) if p.etcd_tls is not None else None
        self.etcd_members = plan_members(logs / "etcd", ETCD_MEMBERS, tls)
        self.journal_url = journal_url(self.etcd_members)
        token = f"antfleet-{os.getpid()}-{int(time.time())}"
        return [Child(m.name, [], logs / f"{m.name}.log", death_signal=PARENT_GONE,
                      program=member_argv(exe, m, self.etcd_members, token))
                for m in self.etcd_members]

    def start(self) -> None:
        self.plan.run_dir.mkdir(parents=True, exist_ok=True)
        if self.plan.embedded_router:
            check_port_free(self.plan.endpoint)
        if self.plan.live is not None:
            from antfleet.live import LiveError, check_listen_free

            try:
                check_listen_free(self.plan.live)  # refused before anything starts
            except LiveError as exc:
                raise LaunchError(str(exc)) from None
        env = child_env({**os.environ, "PYTHONUNBUFFERED": "1"})
        try:
            self._start_all(env)
        except BaseException:
            self.stop()  # nothing half-started is left behind
            raise

    def _start_all(self, env: dict[str, str]) -> None:
        for child in self.specs():
            self._spawn(child, env, "wb")
            self.children.append(child)
            if child.name == "router":
                self._wait_router()
            elif self.etcd_members and child.name == self.etcd_members[-1].name:
                self._wait_etcd()
            elif child.name == "broker" and self.plan.vda5050 is not None:
                self._wait_broker(self.plan.vda5050.replace("mqtt://", "tcp/"))

    def _wait_broker(self, endpoint: str, timeout: float = 30.0) -> None:
        broker = self.child("broker")
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if not broker.running:
                raise LaunchError(f"the MQTT broker ({self.plan.vda5050_broker}) exited at "
                                  f"start; log {broker.log_path}")
            if listening(endpoint):
                return
            time.sleep(0.05)
        raise LaunchError(f"the MQTT broker ({self.plan.vda5050_broker}) did not listen on "
                          f"{endpoint} within {timeout:g} s")

    def _wait_etcd(self, timeout: float = 60.0) -> None:
        from antfleet.etcd_local import EtcdStartError, wait_healthy

        try:
            wait_healthy(self.etcd_members, timeout, lambda m: self.child(m.name).running)
        except EtcdStartError as exc:
            raise LaunchError(f"up --ha: {exc} (logs in {self.plan.run_dir})") from None

    def _spawn(self, child: Child, env: dict[str, str], mode: str) -> None:
        child.log = open(child.log_path, mode)  # noqa: SIM115 - closed in stop()
        argv = child.program or [sys.executable, "-m", "antfleet", *child.args]
        child.proc = subprocess.Popen(argv,
                                      stdout=child.log, stderr=subprocess.STDOUT, env=env,
                                      start_new_session=True,
                                      preexec_fn=None if child.death_signal is None
                                      else die_with_parent(child.death_signal))
        child.expected_exit = False

    def restart(self, name: str) -> None:
        """Start child `name` again with the same arguments, its log appended (fault tests:
        the caller killed it). Waits for a restarted router to listen, and for a restarted
        etcd member to be healthy."""
        child = self.child(name)
        if child.proc is not None and child.proc.poll() is None:
            raise LaunchError(f"{name} is still running (pid {child.proc.pid})")
        if child.log is not None:
            child.log.close()
        self._spawn(child, child_env({**os.environ, "PYTHONUNBUFFERED": "1"}), "ab")
        if name == "router":
            self._wait_router()
        elif name in {m.name for m in self.etcd_members}:
            self._wait_etcd()

    def kill(self, name: str, sig: int = signal.SIGKILL) -> None:
        """Send `sig` to child `name` as a fault (a SIGKILLed child is not 'died' in died())."""
        child = self.child(name)
        if child.proc is not None and child.proc.poll() is None:
            if sig in (signal.SIGKILL, signal.SIGTERM, signal.SIGINT):
                child.expected_exit = True
            child.proc.send_signal(sig)
            if sig == signal.SIGKILL:
                child.proc.wait(10)

    def _wait_router(self, timeout: float = 30.0) -> None:
        """The router listens, or LaunchError with what its log says."""
        from antfleet.readiness import last_lines

        router = self.child("router")
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if not router.running:
                raise LaunchError(f"router exited (code {router.proc and router.proc.returncode})"
                                  f" at start; log {router.log_path}: "
                                  f"{last_lines(router.log_path)}")
            if listening(self.plan.endpoint):
                return
            time.sleep(0.05)
        raise LaunchError(f"router did not listen on {self.plan.endpoint} within {timeout:g} s;"
                          f" log {router.log_path}")

    def child(self, name: str) -> Child:
        for c in self.children:
            if c.name == name:
                return c
        raise KeyError(name)

    def died(self) -> list[Child]:
        """Children that exited without being asked to."""
        return [c for c in self.children
                if c.proc is not None and c.proc.poll() is not None and not c.expected_exit]

    def stop(self, timeout: float = 15.0) -> dict[str, int]:
        """SIGINT in reverse dependency order; returns each child's exit code."""
        # VDA agents first, then the bridge (it hears their OFFLINE), then the broker;
        # every dispatcher together (the leader resigns on its etcd), then the etcd
        # members one at a time (together each waits ~7 s for the others' votes).
        etcd = [m.name for m in self.etcd_members]
        services = ("vda5050-bridge", "broker", "dispatcher", *etcd, "recorder", "router")
        groups = [[c for c in self.children if _group(c.name) not in services]] + [
            [c for c in self.children if _group(c.name) == name] for name in services]
        codes: dict[str, int] = {}
        for group in groups:
            for c in group:
                c.expected_exit = True
                if c.running and c.proc is not None:
                    c.proc.send_signal(signal.SIGINT)
            for c in group:
                if c.proc is None:
                    continue
                try:
                    c.proc.wait(timeout)
                except subprocess.TimeoutExpired:
                    c.proc.kill()
                    c.proc.wait(5)
                codes[c.name] = int(c.proc.returncode)
                if c.log is not None:
                    c.log.close()
        return codes


def _group(name: str) -> str:
    """The stop group of child `name`: every dispatcher of `up --ha` stops with the first."""
    return "dispatcher" if name.startswith("dispatcher-") else name


__all__ = ["BROKERS", "Child", "FleetProcesses", "LaunchError", "LaunchPlan", "broker_child",
           "check_port_free", "free_tcp_endpoint", "listening", "pick_broker"]
