"""Pure parts of the launcher and demo: effective config and the demo scenario."""

from __future__ import annotations

from pathlib import Path

from antfleet.demo import demo_orders
from antfleet.fleetconf import effective_config, write_config
from antfleet.launcher import FleetProcesses, LaunchPlan, port_of
from schemas.config import load_fleet_config

REPO = Path(__file__).resolve().parents[2]


def test_effective_config_overrides() -> None:
    """--robots and --speed override the file; extra robots get further docks."""
    cfg = effective_config(str(REPO / "deploy" / "fleet.toml"), 6, 25.0)
    assert [r.robot_id for r in cfg.robots] == ["r1", "r2", "r3", "r4", "r5", "r6"]
    assert cfg.robots[5].start == "dock6" and cfg.speed == 25.0
    assert cfg.map.kind == "warehouse" and cfg.map.docks >= 6
    assert [r.robot_id for r in effective_config(None, 2, None).robots] == ["r1", "r2"]


def test_written_config_round_trips(tmp_path: Path) -> None:
    """Children read back exactly the config the launcher wrote."""
    cfg = effective_config(None, 3, 10.0)
    assert load_fleet_config(write_config(cfg, tmp_path)) == cfg


def test_children_and_stop_order(tmp_path: Path) -> None:
    """Router first, recorder before the dispatcher, one agent per robot with the shared clock."""
    cfg = effective_config(None, 2, 10.0)
    plan = LaunchPlan(config=cfg, config_path=tmp_path / "f.json", run_dir=tmp_path,
                      endpoint="tcp/127.0.0.1:1", embedded_router=True,
                      record=tmp_path / "r.mcap", epoch=1000.0)
    names = [c.name for c in FleetProcesses(plan).specs()]
    assert names == ["router", "recorder", "dispatcher", "r1", "r2"]
    for child in FleetProcesses(plan).specs()[1:]:
        args = child.args
        assert args[args.index("--epoch") + 1] == "1000.0", child.name
        assert args[args.index("--speed") + 1] == "10.0", child.name


def test_demo_orders_are_seeded_and_valid() -> None:
    """Same seed, same scenario; windows open 5-30 s after acceptance like the paper's."""
    a = demo_orders(["s01", "s02", "s03"], 30, seed=3)
    b = demo_orders(["s01", "s02", "s03"], 30, seed=3)
    assert a == b and len(a) == 30
    assert [x.submit_at for x in a] == sorted(x.submit_at for x in a)
    for item in a:
        for t in item.order.tasks:
            assert 5.0 <= t.window.earliest <= 30.0 < t.window.latest


def test_per_identity_zenoh_configs(tmp_path: Path) -> None:
    """With --zenoh-config-dir each child connects with its own identity's file."""
    import pytest

    from antfleet.launcher import LaunchError

    cfg = effective_config(None, 1, 10.0)
    conf = tmp_path / "conf"
    conf.mkdir()
    for name in ("router", "dispatcher", "recorder", "robot-r1", "client"):
        (conf / f"{name}.json5").write_text("{}")
    plan = LaunchPlan(config=cfg, config_path=tmp_path / "f.json", run_dir=tmp_path,
                      endpoint="tls/127.0.0.1:1", embedded_router=True,
                      record=tmp_path / "r.mcap", zenoh_config_dir=conf)
    by_name = {c.name: c.args for c in FleetProcesses(plan).specs()}
    for name, ident in (("router", "router"), ("dispatcher", "dispatcher"),
                        ("recorder", "recorder"), ("r1", "robot-r1")):
        args = by_name[name]
        assert args[args.index("--zenoh-config") + 1] == str(conf / f"{ident}.json5")
    (conf / "robot-r1.json5").unlink()
    with pytest.raises(LaunchError, match="robot-r1.json5 is missing"):
        FleetProcesses(plan).specs()


def test_tcp_and_tls_endpoints_have_a_port_to_probe_and_the_others_none() -> None:
    """TLS runs over TCP, so `up` waits for a tls/ router as for a tcp/ one."""
    assert port_of("tcp/127.0.0.1:7447") == ("127.0.0.1", 7447)
    assert port_of("tls/127.0.0.1:7448") == ("127.0.0.1", 7448)
    assert port_of("tls/[::1]:7449?iface=lo") == ("::1", 7449)
    assert port_of("tcp/localhost:7450#rel=1") == ("localhost", 7450)
    for other in ("udp/127.0.0.1:7447", "quic/127.0.0.1:7447", "unixsock-stream//tmp/z",
                  "tcp/nohost"):
        assert port_of(other) is None, other


def test_vda5050_children_and_the_bridge_identity(tmp_path: Path) -> None:
    """up --vda5050: the broker (amqtt as our own command), the bridge with the
    vda5050-bridge config of a --zenoh-config-dir, then VDA agents without Zenoh."""
    import pytest

    from antfleet.launcher import LaunchError, pick_broker

    confs = tmp_path / "conf"
    confs.mkdir()
    for who in ("router", "dispatcher", "vda5050-bridge"):
        (confs / f"{who}.json5").write_text("{}")
    cfg = effective_config(None, 2, 10.0)
    plan = LaunchPlan(config=cfg, config_path=tmp_path / "f.json", run_dir=tmp_path,
                      endpoint="tcp/127.0.0.1:1", embedded_router=True, epoch=1.0,
                      zenoh_config_dir=confs, vda5050="mqtt://127.0.0.1:1884",
                      vda5050_broker="amqtt")
    specs = {c.name: c for c in FleetProcesses(plan).specs()}
    assert list(specs) == ["router", "dispatcher", "broker", "vda5050-bridge", "r1", "r2"]
    assert specs["broker"].args == ["mqtt-broker", "--listen", "127.0.0.1:1884"]
    bridge = specs["vda5050-bridge"].args
    assert bridge[bridge.index("--zenoh-config") + 1] == str(confs / "vda5050-bridge.json5")
    assert "--zenoh-config" not in specs["r1"].args and "--vda5050" in specs["r1"].args
    with pytest.raises(LaunchError, match="not auto, mosquitto or amqtt"):
        pick_broker("hivemq")
    assert pick_broker("amqtt") == "amqtt"  # a dependency: always there


def test_a_mosquitto_broker_dies_with_up(tmp_path: Path) -> None:
    """mosquitto has no parent guard of its own: up asks the kernel to SIGTERM it when up
    dies (amqtt is our own command and guards itself)."""
    import signal

    import pytest

    from antfleet.launcher import broker_child, mosquitto_exe

    if mosquitto_exe() is None:
        pytest.skip("mosquitto is not installed (make broker)")
    child = broker_child("mosquitto", tmp_path, 1884)
    assert child.death_signal == signal.SIGTERM
    assert broker_child("amqtt", tmp_path, 1884).death_signal is None
