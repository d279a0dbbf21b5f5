"""The bridge and the VDA agent fail in one line, exit 3, when nothing answers."""

from __future__ import annotations

import subprocess
import sys

from tests.procs import REPO, endpoint, free_port


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "antfleet", *args], cwd=REPO,
                          capture_output=True, text=True, timeout=120)


def test_bridge_without_a_router_exits_3_in_one_line() -> None:
    """No router within --connect-timeout: one line naming it, exit 3."""
    r = _run("vda5050-bridge", "--broker", f"mqtt://127.0.0.1:{free_port()}", "--connect",
             endpoint(free_port()), "--connect-timeout", "1", "--epoch", "1", "--speed", "1")
    assert r.returncode == 3, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "no Zenoh router at" in lines[0], r.stderr


def test_vda_agent_without_a_broker_exits_3_in_one_line() -> None:
    """No broker listening: one line naming it, exit 3."""
    r = _run("agent", "--vda5050", f"mqtt://127.0.0.1:{free_port()}", "--id", "r1")
    assert r.returncode == 3, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "no MQTT broker at mqtt://127.0.0.1:" in lines[0], r.stderr


def test_a_bad_broker_url_is_an_input_error() -> None:
    r = _run("agent", "--vda5050", "tcp://x:1", "--id", "r1")
    assert r.returncode == 1 and "is not mqtt://HOST:PORT" in r.stderr, r.stderr


def test_mqtt_broker_on_a_taken_port_is_one_line() -> None:
    """`antfleet mqtt-broker` where something listens already: one line, exit 1."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        r = _run("mqtt-broker", "--listen", f"127.0.0.1:{s.getsockname()[1]}")
    assert r.returncode == 1, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot listen on 127.0.0.1:" in lines[0], r.stderr
