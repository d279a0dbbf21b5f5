"""The secure example enforced by a real router: mTLS identities + the generated per-robot ACL.

Certificates come from deploy/secure/gen_certs.sh, the router config from
deploy/secure/gen_acl.py, the router is `antfleet router --zenoh-config ...`;
every session below connects with one identity's generated client config.
Each negative check publishes many times over about a second and is bracketed
by a positive control on the same subscribers, so a subscriber that hears
nothing cannot fake a pass.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from fleetbus import open_session
from schemas.keys import FleetKeys
from schemas.transport import SessionSettings
from tests.e2e.secure import secure_router
from tests.procs import REPO, free_port, spawn, stop, wait_for, wait_port

pytestmark = [
    pytest.mark.e2e,
    pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl is not installed"),
]

FLEET = "secure"
KEYS = FleetKeys(FLEET)
FLEET_TOML = f"""
fleet = "{FLEET}"
[[robots]]
robot_id = "r1"
start = "dock1"
[[robots]]
robot_id = "r2"
start = "dock2"
"""
NEGATIVE_ROUNDS = 20  # forged samples per key, spread over ~1 s
ROUND_S = 0.05


@dataclass
class SecureFleet:
    endpoint: str
    confs: Path

    def session(self, identity: str) -> Any:
        return open_session(SessionSettings(mode="client", connect=(self.endpoint,),
                                            config_file=str(self.confs / f"{identity}.json5")))


@pytest.fixture(scope="module")
def secure_fleet(tmp_path_factory: pytest.TempPathFactory) -> Iterator[SecureFleet]:
    """Certs + ACL for a 2-robot fleet, and a real router enforcing them on tls/127.0.0.1."""
    tmp = tmp_path_factory.mktemp("secure")
    with secure_router(tmp, FLEET_TOML) as endpoint:
        yield SecureFleet(endpoint, tmp / "conf")


@dataclass
class Inbox:
    """What one subscriber received, filled from zenoh's callback thread."""

    samples: list[tuple[str, bytes]] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def __call__(self, sample: Any) -> None:
        with self.lock:
            self.samples.append((str(sample.key_expr), sample.payload.to_bytes()))

    def count(self, key: str | None = None, payload: bytes | None = None) -> int:
        with self.lock:
            return sum(1 for k, p in self.samples
                       if (key is None or k == key) and (payload is None or p == payload))


def _subscribe(stack: ExitStack, session: Any, key: str) -> Inbox:
    inbox = Inbox()
    sub = session.declare_subscriber(key, inbox)
    stack.callback(sub.undeclare)
    return inbox


def _until_received(put: Any, inboxes: list[Inbox], key: str, payload: bytes,
                    what: str) -> None:
    """Positive control: publish until every inbox holds `payload` on `key`."""
    def arrived() -> bool:
        put(key, payload)
        return all(i.count(key, payload) > 0 for i in inboxes)

    wait_for(arrived, 10.0, what, period=0.1)


def test_robot_cannot_publish_plans_but_the_dispatcher_can(secure_fleet: SecureFleet) -> None:
    """robot-r1 forges plans for r1 and r2: nobody hears them; the dispatcher's plans arrive."""
    with ExitStack() as stack:
        dispatcher = stack.enter_context(secure_fleet.session("dispatcher"))
        recorder = stack.enter_context(secure_fleet.session("recorder"))
        r1 = stack.enter_context(secure_fleet.session("robot-r1"))
        r2 = stack.enter_context(secure_fleet.session("robot-r2"))
        watchers = [_subscribe(stack, dispatcher, KEYS.robot_plan()),
                    _subscribe(stack, recorder, KEYS.all()),
                    _subscribe(stack, r2, KEYS.robot_plan())]
        states = watchers[1]

        _until_received(dispatcher.put, watchers, KEYS.robot_plan("r2"), b"plan-before",
                        "the dispatcher's plan before the forgeries")
        for i in range(NEGATIVE_ROUNDS):
            r1.put(KEYS.robot_plan("r1"), b"forged")
            r1.put(KEYS.robot_plan("r2"), b"forged")
            # r1's session is live and allowed its own state: proves the puts went out.
            r1.put(KEYS.robot_state("r1"), f"r1-state-{i}".encode())
            time.sleep(ROUND_S)
        _until_received(dispatcher.put, watchers, KEYS.robot_plan("r2"), b"plan-after",
                        "the dispatcher's plan after the forgeries")
        time.sleep(0.2)  # anything forged still in flight would have landed by now

        assert [w.count(payload=b"forged") for w in watchers] == [0, 0, 0]
        assert states.count(KEYS.robot_state("r1")) >= NEGATIVE_ROUNDS // 2


def test_robot_publishes_only_its_own_state_and_events(secure_fleet: SecureFleet) -> None:
    """robot-r1's state and events arrive; what it puts on r2's keys never does."""
    with ExitStack() as stack:
        dispatcher = stack.enter_context(secure_fleet.session("dispatcher"))
        recorder = stack.enter_context(secure_fleet.session("recorder"))
        r1 = stack.enter_context(secure_fleet.session("robot-r1"))
        watchers = [_subscribe(stack, dispatcher, f"{KEYS.prefix}/robots/**"),
                    _subscribe(stack, recorder, KEYS.all())]

        _until_received(r1.put, watchers, KEYS.robot_state("r1"), b"own-before",
                        "r1's own state before the forgeries")
        for _ in range(NEGATIVE_ROUNDS):
            r1.put(KEYS.robot_state("r2"), b"forged")
            r1.put(KEYS.robot_events("r2"), b"forged")
            r1.put(KEYS.robot_events("r1"), b"own-event")
            r1.put(KEYS.fleet_status(), b"forged")
            time.sleep(ROUND_S)
        _until_received(r1.put, watchers, KEYS.robot_state("r1"), b"own-after",
                        "r1's own state after the forgeries")
        time.sleep(0.2)

        assert [w.count(payload=b"forged") for w in watchers] == [0, 0]
        assert all(w.count(KEYS.robot_events("r1"), b"own-event") > 0 for w in watchers)


def test_only_the_dispatcher_serves_orders(secure_fleet: SecureFleet) -> None:
    """A robot's queryable on orders/submit is refused; a client's query reaches the dispatcher."""
    with ExitStack() as stack:
        dispatcher = stack.enter_context(secure_fleet.session("dispatcher"))
        client = stack.enter_context(secure_fleet.session("client"))
        r1 = stack.enter_context(secure_fleet.session("robot-r1"))
        r2 = stack.enter_context(secure_fleet.session("robot-r2"))
        for session, answer in ((dispatcher, b"accepted"), (r2, b"hijacked")):
            q = session.declare_queryable(
                KEYS.orders_submit(), lambda query, a=answer: query.reply(query.key_expr, a))
            stack.callback(q.undeclare)

        def ask(session: Any) -> list[bytes]:
            return [r.ok.payload.to_bytes() for r in
                    session.get(KEYS.orders_submit(), payload=b"{}", timeout=1.0) if r.ok]

        wait_for(lambda: ask(client) == [b"accepted"], 10.0, "the dispatcher's answer")
        assert [ask(client) for _ in range(3)] == [[b"accepted"]] * 3
        assert ask(r1) == []  # robots may not submit orders


def test_only_operators_and_the_dispatcher_reach_a_robots_pause(
        secure_fleet: SecureFleet) -> None:
    """robots/r1/pause: r1 serves it, the recorder may not (its queryable never answers);
    the operator (`client`: the fleet lists no clients) and the dispatcher reach r1's,
    another robot and the bridge reach nothing. (A session's own queryable answers its
    own queries without the router, so the askers hold none.)"""
    with ExitStack() as stack:
        sessions = {who: stack.enter_context(secure_fleet.session(who)) for who in (
            "dispatcher", "client", "robot-r1", "robot-r2", "vda5050-bridge", "recorder")}
        for who, answer in (("robot-r1", b"r1"), ("recorder", b"hijacked")):
            q = sessions[who].declare_queryable(
                KEYS.robot_pause("r1"), lambda query, a=answer: query.reply(query.key_expr, a))
            stack.callback(q.undeclare)

        def ask(who: str) -> list[bytes]:
            return [r.ok.payload.to_bytes() for r in sessions[who].get(
                KEYS.robot_pause("r1"), payload=b'{"paused": true}', timeout=1.0) if r.ok]

        wait_for(lambda: ask("client") == [b"r1"], 10.0, "r1's answer to the operator")
        assert ask("dispatcher") == [b"r1"] and ask("client") == [b"r1"]
        assert ask("robot-r2") == [] and ask("vda5050-bridge") == []


def test_cached_plan_and_tokens_pass_the_acl(secure_fleet: SecureFleet) -> None:
    """A late robot gets its cached plan (zenoh-ext history); it holds only its own alive token."""
    import zenoh.ext

    with ExitStack() as stack:
        dispatcher = stack.enter_context(secure_fleet.session("dispatcher"))
        pub = zenoh.ext.declare_advanced_publisher(
            dispatcher, KEYS.robot_plan("r1"), cache=zenoh.ext.CacheConfig(max_samples=1),
            publisher_detection=True)
        stack.callback(pub.undeclare)
        pub.put(b"cached-plan")
        alive = Inbox()
        watch = dispatcher.liveliness().declare_subscriber(KEYS.robot_alive(), alive,
                                                           history=True)
        stack.callback(watch.undeclare)

        r1 = stack.enter_context(secure_fleet.session("robot-r1"))
        plans = Inbox()
        sub = zenoh.ext.declare_advanced_subscriber(
            r1, KEYS.robot_plan("r1"), plans,
            history=zenoh.ext.HistoryConfig(detect_late_publishers=True))
        stack.callback(sub.undeclare)
        stack.callback(r1.liveliness().declare_token(KEYS.robot_alive("r2")).undeclare)
        stack.callback(r1.liveliness().declare_token(KEYS.robot_alive("r1")).undeclare)

        wait_for(lambda: plans.count(KEYS.robot_plan("r1"), b"cached-plan") > 0, 10.0,
                 "r1's cached plan through the ACL")
        wait_for(lambda: alive.count(KEYS.robot_alive("r1")) > 0, 10.0, "r1's alive token")
        time.sleep(0.3)
        assert alive.count(KEYS.robot_alive("r2")) == 0


def test_the_vda_bridge_speaks_for_every_robot_but_plans_nothing(
        secure_fleet: SecureFleet) -> None:
    """vda5050-bridge publishes r1's and r2's states and events and holds their tokens
    (the dispatcher's credentials may do none of it, as `up --vda5050` once used); its
    forged plans and fleet status never arrive."""
    with ExitStack() as stack:
        dispatcher = stack.enter_context(secure_fleet.session("dispatcher"))
        recorder = stack.enter_context(secure_fleet.session("recorder"))
        bridge = stack.enter_context(secure_fleet.session("vda5050-bridge"))
        watchers = [_subscribe(stack, dispatcher, f"{KEYS.prefix}/**"),
                    _subscribe(stack, recorder, KEYS.all())]
        alive = Inbox()
        watch = dispatcher.liveliness().declare_subscriber(KEYS.robot_alive(), alive,
                                                           history=True)
        stack.callback(watch.undeclare)
        for rid in ("r1", "r2"):
            stack.callback(bridge.liveliness().declare_token(KEYS.robot_alive(rid)).undeclare)
            _until_received(bridge.put, watchers, KEYS.robot_state(rid), b"bridged",
                            f"{rid}'s state from the bridge")
            _until_received(bridge.put, watchers, KEYS.robot_events(rid), b"bridged",
                            f"{rid}'s events from the bridge")
        for _ in range(NEGATIVE_ROUNDS):
            bridge.put(KEYS.robot_plan("r1"), b"forged")
            bridge.put(KEYS.fleet_status(), b"forged")
            dispatcher.put(KEYS.robot_state("r2"), b"as-dispatcher")  # its own sub hears it
            time.sleep(ROUND_S)
        _until_received(bridge.put, watchers, KEYS.robot_state("r1"), b"bridged-after",
                        "r1's state from the bridge after the forgeries")
        wait_for(lambda: alive.count(KEYS.robot_alive("r1")) > 0
                 and alive.count(KEYS.robot_alive("r2")) > 0, 10.0, "the bridge's tokens")
        time.sleep(0.2)
        assert [w.count(payload=b"forged") for w in watchers] == [0, 0]
        assert watchers[1].count(payload=b"as-dispatcher") == 0


def test_real_agent_runs_under_its_robot_credentials(secure_fleet: SecureFleet,
                                                     tmp_path: Path) -> None:
    """`antfleet agent` with robot-r1's config: its state and alive token reach the dispatcher."""
    config = secure_fleet.confs.parent / "fleet.toml"
    with ExitStack() as stack:
        dispatcher = stack.enter_context(secure_fleet.session("dispatcher"))
        states = _subscribe(stack, dispatcher, KEYS.robot_state())
        alive = Inbox()
        watch = dispatcher.liveliness().declare_subscriber(KEYS.robot_alive(), alive,
                                                           history=True)
        stack.callback(watch.undeclare)
        agent = spawn(["agent", "--id", "r1", "--config", str(config),
                       "--connect", secure_fleet.endpoint,
                       "--zenoh-config", str(secure_fleet.confs / "robot-r1.json5"),
                       "--epoch", repr(time.time()), "--speed", "10"], tmp_path / "agent.log")
        stack.callback(stop, agent)
        wait_for(lambda: states.count(KEYS.robot_state("r1")) >= 3 or agent.poll() is not None,
                 20.0, "robot-r1's agent state through the ACL")
        assert agent.poll() is None, (tmp_path / "agent.log").read_text()
        assert alive.count(KEYS.robot_alive("r1")) > 0


def test_linked_site_router_enforces_the_same_rules(secure_fleet: SecureFleet,
                                                    tmp_path: Path) -> None:
    """Site B's router links to A's over mTLS: r1 at B reaches A's recorder, forgeries don't."""
    port = free_port()
    endpoint_b = f"tls/127.0.0.1:{port}"
    certs = secure_fleet.confs.parent / "certs"
    subprocess.run([sys.executable, str(REPO / "deploy/secure/gen_acl.py"),
                    str(secure_fleet.confs.parent / "fleet.toml"), "--certs", str(certs),
                    "--out", str(tmp_path / "site-b"), "--listen", endpoint_b,
                    "--connect", endpoint_b, "--peer-router", secure_fleet.endpoint],
                   check=True, cwd=REPO, capture_output=True, timeout=60)
    # No --listen: `antfleet router` listens where the generated file says (endpoint_b).
    router_b = spawn(["router", "--zenoh-config", str(tmp_path / "site-b" / "router.json5")],
                     tmp_path / "router-b.log")
    with ExitStack() as stack:
        stack.callback(stop, router_b)
        wait_port(port)
        site_b = SecureFleet(endpoint_b, tmp_path / "site-b")
        recorder = stack.enter_context(secure_fleet.session("recorder"))
        seen = _subscribe(stack, recorder, KEYS.all())
        r1 = stack.enter_context(site_b.session("robot-r1"))

        _until_received(r1.put, [seen], KEYS.robot_state("r1"), b"from-site-b",
                        "r1's state from site B at site A")
        for _ in range(NEGATIVE_ROUNDS):
            r1.put(KEYS.robot_plan("r2"), b"forged")
            r1.put(KEYS.robot_state("r2"), b"forged")
            time.sleep(ROUND_S)
        _until_received(r1.put, [seen], KEYS.robot_state("r1"), b"from-site-b-after",
                        "r1's state from site B after the forgeries")
        time.sleep(0.2)
        assert seen.count(payload=b"forged") == 0
