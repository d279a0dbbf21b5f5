"""`antfleet up` as a user runs it: orders in over Zenoh (CLI and Python client), MCAP out."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from dispatcher.client import FleetClient
from schemas.orders import Order, TaskSpec, TimeWindow
from schemas.transport import SessionSettings
from tests.e2e.secure import secure_files
from tests.procs import (
    REPO,
    endpoint,
    free_port,
    spawn,
    stop,
    wait_for,
    wait_live_robots,
    wait_port,
)

pytestmark = pytest.mark.e2e


def _cli(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "antfleet", *args], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout)


def test_up_serves_orders_from_cli_and_client_and_records(tmp_path: Path) -> None:
    """Two orders (CLI --wait and FleetClient) complete; Ctrl-C finalises an analysable MCAP."""
    port = free_port()
    ep = endpoint(port)
    mcap = tmp_path / "run.mcap"
    up = spawn(["up", "--robots", "2", "--speed", "20", "--listen", ep, "--record", str(mcap),
                "--run-dir", str(tmp_path / "run"), "--quiet"], tmp_path / "up.log")
    try:
        # A client gives up on a router that is not there within its connect timeout (5 s):
        # wait for up's router first; a loaded machine takes seconds to start it.
        wait_port(port, 60.0)
        with FleetClient(SessionSettings(connect=(ep,)), timeout=10.0) as client:
            wait_live_robots(client, 2, 60.0, "dispatcher to report 2 live robots")
            stations = sorted(s.name for s in client.fleet_map().stations)
            cli = _cli("submit", "--task", stations[0], "--window", "0", "400",
                       "--service", "1", "--order-id", "cli-1", "--wait", "--wait-timeout", "60",
                       "--connect", ep)
            assert cli.returncode == 0, cli.stdout + cli.stderr
            assert "accepted cli-1" in cli.stdout and "cli-1: completed" in cli.stdout
            order = Order(order_id="py-1", tasks=[
                TaskSpec(task_id="a", station=stations[-1],
                         window=TimeWindow(earliest=0, latest=400), service_time=1.0)])
            final = client.submit_and_wait(order, timeout=60.0)
            assert final.state == "completed", final
            bad = _cli("submit", "--task", "no-such-station", "--window", "0", "10",
                       "--connect", ep)
            assert bad.returncode == 2 and "unknown_station" in bad.stdout, bad.stdout
    finally:
        code = stop(up, signal.SIGINT, timeout=40.0)
    log = (tmp_path / "up.log").read_text()
    assert code == 0, log
    res = _cli("analyze", str(mcap), "--json")
    assert res.returncode == 0, res.stderr
    report = json.loads(res.stdout)
    assert report["fleet"]["completed"] == 2
    assert report["fleet"]["completion_pct"] == pytest.approx(100.0)
    assert report["clearance"] is None or report["clearance"]["distance"] > 0


@pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl is not installed")
def test_up_over_tls_with_per_identity_configs_serves_an_order(tmp_path: Path) -> None:
    """`up --zenoh-config-dir` on the secure recipe's files (mTLS, ACL): the fleet gets
    ready and a client under its own certificate has an order completed. The launcher
    once took a tls/ endpoint for listening at once and its watcher failed to connect."""
    port = free_port()
    ep = f"tls/127.0.0.1:{port}"
    conf = secure_files(tmp_path, 'fleet = "tls"\nspeed = 20.0\n[[robots]]\nrobot_id = "r1"\n'
                        'start = "dock1"\n[[robots]]\nrobot_id = "r2"\nstart = "dock2"\n', ep)
    log = tmp_path / "up.log"
    up = spawn(["up", "--config", str(tmp_path / "fleet.toml"), "--zenoh-config-dir",
                str(conf), "--listen", ep, "--run-dir", str(tmp_path / "run"), "--quiet"], log)
    try:
        wait_for(lambda: "fleet ready" in log.read_text() or up.poll() is not None, 120.0,
                 "antfleet up to report the fleet ready")
        assert up.poll() is None, log.read_text()
        settings = SessionSettings(connect=(ep,), config_file=str(conf / "client.json5"))
        with FleetClient(settings, fleet="tls", timeout=10.0) as client:
            order = Order(order_id="tls-1", tasks=[
                TaskSpec(task_id="a", station="s03", window=TimeWindow(earliest=0, latest=400),
                         service_time=1.0)])
            assert client.submit_and_wait(order, timeout=60.0).state == "completed"
    finally:
        code = stop(up, signal.SIGINT, timeout=40.0)
    assert code == 0, log.read_text()
