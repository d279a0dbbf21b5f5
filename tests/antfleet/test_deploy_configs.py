"""The shipped deploy/ files: Zenoh configs load, systemd units are whole, the ACL is per robot."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import pytest
import zenoh

from antfleet import acl
from antfleet.cli import build_parser
from schemas.config import load_fleet_config
from schemas.keys import FleetKeys
from tests.procs import REPO

DEPLOY = REPO / "deploy"
ZENOH_CONFIGS = sorted((DEPLOY / "zenoh").glob("*.json5"))
UNITS = sorted((DEPLOY / "systemd").glob("*.service"))


def _load_gen_acl():  # type: ignore[no-untyped-def]
    import importlib.util

    spec = importlib.util.spec_from_file_location("gen_acl", DEPLOY / "secure" / "gen_acl.py")
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_role_has_a_zenoh_config() -> None:
    """router, dispatcher, agent, client and recorder configs are all shipped."""
    assert {p.stem for p in ZENOH_CONFIGS} >= {"router", "dispatcher", "agent", "client",
                                                "recorder"}


@pytest.mark.parametrize("path", ZENOH_CONFIGS, ids=lambda p: p.name)
def test_zenoh_config_loads_with_explicit_endpoints(path: Path) -> None:
    """zenoh.Config.from_file accepts it (it rejects unknown keys); no multicast scouting."""
    conf = zenoh.Config.from_file(str(path))
    expected = "router" if path.stem == "router" else "client"
    assert json.loads(conf.get_json("mode")) == expected
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(conf.get_json("timestamping/enabled")) is True
    side = "listen" if expected == "router" else "connect"
    assert json.loads(conf.get_json(f"{side}/endpoints")), f"{path.name}: no {side} endpoints"
    assert "//" in path.read_text(), f"{path.name}: settings are not explained"


def _unit(path: Path) -> dict[str, dict[str, list[str]]]:
    """systemd's INI dialect: keys may repeat (Environment=), so values are lists."""
    sections: dict[str, dict[str, list[str]]] = {}
    current: dict[str, list[str]] | None = None
    for line in path.read_text().splitlines():
        line = line.strip()
        if not line or line.startswith(("#", ";")):
            continue
        if line.startswith("["):
            current = sections.setdefault(line.strip("[]"), {})
            continue
        assert current is not None, f"{path.name}: {line!r} outside a section"
        key, sep, value = line.partition("=")
        assert sep, f"{path.name}: {line!r} is not key=value"
        current.setdefault(key, []).append(value)
    return sections


def test_the_units_are_shipped() -> None:
    """router, dispatcher, recorder, the per-robot agent template; for the hot standby an
    etcd member and the dispatcher on etcd."""
    assert {p.name for p in UNITS} == {"antfleet-router.service", "antfleet-dispatcher.service",
                                       "antfleet-recorder.service", "antfleet-agent@.service",
                                       "antfleet-etcd.service",
                                       "antfleet-dispatcher-ha.service"}


@pytest.mark.parametrize("path", UNITS, ids=lambda p: p.name)
def test_unit_has_restart_and_clean_stop(path: Path) -> None:
    """Restart=on-failure, SIGINT for a clean shutdown (etcd: its own SIGTERM, whose
    re-raised signal is its clean exit), a stop timeout, an install target."""
    unit = _unit(path)
    service = unit["Service"]
    assert unit["Unit"]["Description"]
    assert service["Restart"] == ["on-failure"]
    if path.name == "antfleet-etcd.service":
        assert "KillSignal" not in service and service["SuccessExitStatus"] == ["SIGTERM"]
    else:
        assert service["KillSignal"] == ["SIGINT"]
    assert int(service["TimeoutStopSec"][0]) > 0
    assert service["ExecStart"][0].startswith("/")
    assert unit["Install"]["WantedBy"] == ["multi-user.target"]


def _environment(unit: dict[str, dict[str, list[str]]]) -> dict[str, str]:
    """The unit's own Environment= values (VAR=value, the whole assignment maybe quoted)."""
    out = {}
    for line in unit["Service"].get("Environment", []):
        name, _, value = line.strip('"').partition("=")
        out[name] = value
    return out


@pytest.mark.parametrize("path", UNITS, ids=lambda p: p.name)
def test_unit_command_line_parses(path: Path) -> None:
    """The antfleet arguments in ExecStart parse with the real CLI (if that command exists).
    A bare `$VAR` word is systemd's split form: the unit's default value, as words."""
    unit = _unit(path)
    exec_start = unit["Service"]["ExecStart"][0]
    if path.name == "antfleet-etcd.service":
        assert exec_start == "/usr/bin/etcd"  # every flag from ETCD_* in its EnvironmentFile
        return
    tail = exec_start.split("bin/antfleet ", 1)[1].rstrip("'")
    env = _environment(unit)
    tail = re.sub(r"(?<=\s)\$(\w+)(?=\s|$)", lambda m: env.get(m.group(1), ""), tail)
    tail = re.sub(r"\$\([^)]*\)", "TIME", tail)  # the recorder's $(date ...) in its file name
    tail = re.sub(r"\$\{?(\w+)\}?", r"\1", tail).replace("%i", "r1").replace('"', "")
    argv = shlex.split(tail)
    if path.name.startswith("antfleet-agent@"):
        assert argv[:3] == ["agent", "--id", "r1"]
    parser = build_parser()
    commands: dict[str, object] = dict(
        parser._subparsers._group_actions[0].choices or {})  # type: ignore[union-attr, arg-type]
    if argv[0] not in commands:
        pytest.skip(f"`antfleet {argv[0]}` is not registered yet")
    args = parser.parse_args(argv)
    assert args.zenoh_config


def test_gen_acl_writes_loadable_configs_with_per_robot_rules(tmp_path: Path) -> None:
    """gen_acl on deploy/fleet.toml: JSON5 zenoh accepts, one subject and publish rule per robot."""
    gen_acl = _load_gen_acl()
    assert gen_acl.main([str(DEPLOY / "fleet.toml"), "--certs", str(tmp_path / "certs"),
                         "--out", str(tmp_path)]) == 0
    cfg = load_fleet_config(DEPLOY / "fleet.toml")
    keys = FleetKeys(cfg.fleet)
    for path in tmp_path.glob("*.json5"):
        zenoh.Config.from_file(str(path))
    router = json.loads(re.sub(r"^//.*\n", "", (tmp_path / "router.json5").read_text()))
    ac = router["access_control"]
    assert ac["enabled"] is True and ac["default_permission"] == "deny"
    rules = {r["id"]: r for r in ac["rules"]}
    subjects = {s["id"]: s for s in ac["subjects"]}
    for robot in cfg.robots:
        rid = robot.robot_id
        who = f"robot-{rid}"
        assert subjects[who]["cert_common_names"] == [who]
        assert (tmp_path / f"{who}.json5").exists()
        publish = rules[f"{who}:publish:ingress"]
        assert publish["messages"] == ["put", "reply"]
        assert publish["key_exprs"] == [keys.robot_state(rid), keys.robot_events(rid)]
        assert rules[f"{who}:token:ingress"]["key_exprs"] == [keys.robot_alive(rid)]
    for policy in ac["policies"]:
        assert all(r in rules for r in policy["rules"]), policy["id"]
        assert all(s in subjects for s in policy["subjects"]), policy["id"]
    tls = router["transport"]["link"]["tls"]
    assert tls["enable_mtls"] is True
    assert tls["listen_certificate"].endswith("router.pem")


def test_gen_acl_usrpwd_writes_credentials(tmp_path: Path) -> None:
    """The user/password variant: usernames subjects and a dictionary file zenoh can read."""
    gen_acl = _load_gen_acl()
    assert gen_acl.main([str(DEPLOY / "fleet.toml"), "--auth", "usrpwd",
                         "--out", str(tmp_path)]) == 0
    lines = (tmp_path / "credentials.txt").read_text().splitlines()
    users = [line.split(":", 1)[0] for line in lines]
    assert users == acl.identities(["r1", "r2", "r3", "r4"])
    for path in tmp_path.glob("*.json5"):
        zenoh.Config.from_file(str(path))
    router = json.loads(re.sub(r"^//.*\n", "", (tmp_path / "router.json5").read_text()))
    assert {"id": "robot-r1", "usernames": ["robot-r1"]} in router["access_control"]["subjects"]


def test_gen_acl_lists_robots(capsys: pytest.CaptureFixture[str]) -> None:
    """--list-robots prints the ids gen_certs.sh makes certificates for."""
    assert _load_gen_acl().main(["--list-robots", str(DEPLOY / "fleet.toml")]) == 0
    assert capsys.readouterr().out.split() == ["r1", "r2", "r3", "r4"]


def _allowed(fleet: str, robots: list[str], message: str, flow: str,
             clients: tuple[str, ...] = ("local",),
             operators: tuple[str, ...] | None = None) -> dict[str, set[str]]:
    """identity -> key expressions it is allowed `message` on in `flow`."""
    ac = acl.access_control(fleet, robots, client_ids=clients, operator_ids=operators)
    rules = {r["id"]: r for r in ac["rules"]}  # type: ignore[attr-defined, index]
    out: dict[str, set[str]] = {}
    for policy in ac["policies"]:  # type: ignore[attr-defined]
        for rid in policy["rules"]:
            rule = rules[rid]
            if message in rule["messages"] and flow in rule["flows"]:
                for who in policy["subjects"]:
                    out.setdefault(who, set()).update(rule["key_exprs"])
    return out


def test_only_the_dispatcher_publishes_plans_and_status() -> None:
    """put ingress on plans / fleet and order status: the dispatcher (and linked routers) only."""
    k = FleetKeys("f")
    puts = _allowed("f", ["r1", "r2"], "put", "ingress")
    for key in (k.robot_plan(), k.fleet_status(), k.order_status()):
        assert {who for who, keys in puts.items() if key in keys} == {"dispatcher"}
    for rid in ("r1", "r2"):
        own = {k.robot_state(rid), k.robot_events(rid)}
        assert puts[f"robot-{rid}"] == own | {f"{key}/@adv/**" for key in own}
    assert "recorder" not in puts and "client" not in puts
    assert puts["router"] == {k.all(), f"{k.all()}/@adv/**"}


def test_the_vda_bridge_publishes_for_every_robot_and_nothing_else() -> None:
    """vda5050-bridge: each robot's state and events and its alive token, never a plan."""
    k = FleetKeys("f")
    own = {key for rid in ("r1", "r2") for key in (k.robot_state(rid), k.robot_events(rid))}
    puts = _allowed("f", ["r1", "r2"], "put", "ingress")
    assert puts["vda5050-bridge"] == own | {f"{key}/@adv/**" for key in own}
    tokens = _allowed("f", ["r1", "r2"], "liveliness_token", "ingress")["vda5050-bridge"]
    assert {k.robot_alive("r1"), k.robot_alive("r2")} <= tokens
    assert not {key for key in tokens if "alive" in key and "/@adv/" not in key} - {
        k.robot_alive("r1"), k.robot_alive("r2")}
    serve = _allowed("f", ["r1", "r2"], "declare_queryable", "ingress")
    assert {key for key in serve["vda5050-bridge"] if "/@adv/" not in key} == {
        k.robot_pause("r1"), k.robot_pause("r2")}  # the operator's pause, for its AGVs


def test_only_operators_and_the_dispatcher_may_pause_a_robot() -> None:
    """robots/<id>/pause: each robot serves only its own; the dispatcher and the operator
    clients may query it (the default client when the fleet lists none), no other client,
    robot, bridge or recorder."""
    k = FleetKeys("f")
    serve = _allowed("f", ["r1", "r2"], "declare_queryable", "ingress")
    for rid in ("r1", "r2"):
        assert {key for key in serve[f"robot-{rid}"] if "pause" in key} == {k.robot_pause(rid)}
    for clients, operators, expect in (
            (("local",), None, {"dispatcher", "client"}),
            (("wms", "ops"), ("ops",), {"dispatcher", "client-ops"}),
            (("wms",), (), {"dispatcher"})):
        ask = _allowed("f", ["r1"], "query", "ingress", clients=clients, operators=operators)
        assert {who for who, keys in ask.items() if k.robot_pause() in keys} == expect
        assert not any(k.robot_pause("r1") in keys or k.robot_pause() in keys
                       for who, keys in ask.items() if who not in expect | {"router"})


def test_only_the_dispatcher_serves_orders() -> None:
    """declare_queryable on orders/submit and orders/cancel: the dispatcher only; clients query."""
    k = FleetKeys("f")
    serve = _allowed("f", ["r1"], "declare_queryable", "ingress")
    ask = _allowed("f", ["r1"], "query", "ingress")
    for key in (k.orders_submit(), k.orders_cancel()):
        assert {who for who, keys in serve.items() if key in keys} == {"dispatcher"}
        assert key in ask["client"] and key not in ask.get("robot-r1", set())


def test_each_client_asks_only_on_its_own_keys() -> None:
    """Listed clients: client-<id> may query orders/submit/<id> and orders/cancel/<id> and
    nobody else's, nor the bare keys (the default client's); the dispatcher serves all."""
    k = FleetKeys("f")
    ask = _allowed("f", ["r1"], "query", "ingress", clients=("wms", "ops"))
    serve = _allowed("f", ["r1"], "declare_queryable", "ingress", clients=("wms", "ops"))
    assert "client" not in ask
    for me, other in (("wms", "ops"), ("ops", "wms")):
        mine = ask[f"client-{me}"]
        assert {k.orders_submit(me), k.orders_cancel(me), k.order_status()} <= mine
        assert not {k.orders_submit(other), k.orders_cancel(other), k.orders_submit(),
                    k.orders_submit("*")} & mine
    assert {k.orders_submit("*"), k.orders_cancel("*"), k.orders_submit(),
            k.order_status()} <= serve["dispatcher"]


def test_list_clients_names_the_certificates(capsys: pytest.CaptureFixture[str],
                                             tmp_path: Path) -> None:
    """--list-clients: `client` for a fleet that lists none, else client-<id> per client."""
    gen_acl = _load_gen_acl()
    assert gen_acl.main(["--list-clients", str(DEPLOY / "fleet.toml")]) == 0
    assert capsys.readouterr().out.split() == ["client"]
    listed = tmp_path / "fleet.toml"
    listed.write_text((DEPLOY / "fleet.toml").read_text() + """
[[clients]]
client_id = "wms"
[[clients]]
client_id = "ops"
operator = true
""")
    assert gen_acl.main(["--list-clients", str(listed)]) == 0
    assert capsys.readouterr().out.split() == ["client-wms", "client-ops"]


def test_recorder_subscribes_to_everything() -> None:
    """The recorder may declare a subscriber on the whole fleet and receive every put."""
    k = FleetKeys("f")
    assert k.all() in _allowed("f", ["r1"], "declare_subscriber", "ingress")["recorder"]
    assert k.all() in _allowed("f", ["r1"], "put", "egress")["recorder"]


def test_bad_robot_lists_are_rejected() -> None:
    """Repeated ids and ids that are not key chunks fail, naming the value."""
    with pytest.raises(ValueError, match="r1"):
        acl.access_control("f", ["r1", "r1"])
    with pytest.raises(Exception, match="r/1"):
        acl.access_control("f", ["r/1"])


# --- the hot standby's etcd: client TLS everywhere ------------------------------------------

ETCD_TLS_FILES = {"ETCD_CERT_FILE": "etcd.pem", "ETCD_KEY_FILE": "etcd.key",
                  "ETCD_TRUSTED_CA_FILE": "etcd-ca.pem", "ETCD_PEER_CERT_FILE": "etcd.pem",
                  "ETCD_PEER_KEY_FILE": "etcd.key", "ETCD_PEER_TRUSTED_CA_FILE": "etcd-ca.pem"}


def _etcd_env_is_mutual_tls(env: dict[str, str], where: str) -> None:
    """Clients and peers on https only, certificates required, gen_certs.sh's files."""
    for key in ("ETCD_LISTEN_CLIENT_URLS", "ETCD_LISTEN_PEER_URLS", "ETCD_INITIAL_CLUSTER"):
        urls = [u.split("=")[-1] for u in env[key].split(",")]
        assert all(u.startswith("https://") for u in urls), f"{where}: {key}={env[key]}"
    assert env["ETCD_CLIENT_CERT_AUTH"] == env["ETCD_PEER_CLIENT_CERT_AUTH"] == "true", where
    for key, name in ETCD_TLS_FILES.items():
        assert env[key].rsplit("/", 1)[1] == name, f"{where}: {key}={env[key]}"
    script = (DEPLOY / "secure" / "gen_certs.sh").read_text()
    assert "sign etcd etcd" in script and "newca etcd-ca" in script


def _known_etcd_flags(env: dict[str, str]) -> None:
    """Every ETCD_<FLAG> is a flag of the installed etcd (when there is one)."""
    from antfleet.etcd_local import EtcdMissing, etcd_exe

    try:
        exe = etcd_exe()
    except EtcdMissing:
        return
    import subprocess

    text = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=30)
    flags = set(re.findall(r"--([a-z0-9-]+)", text.stdout + text.stderr))
    unknown = [k for k in env if k[5:].lower().replace("_", "-") not in flags]
    assert not unknown, unknown


def test_the_etcd_member_template_serves_clients_over_mutual_tls() -> None:
    """member.env.example: https client and peer URLs, client certificates required, the
    etcd CA and member certificate gen_certs.sh makes; every variable a real etcd flag."""
    lines = (DEPLOY / "etcd" / "member.env.example").read_text().splitlines()
    env = dict(line.split("=", 1) for line in lines if line and not line.startswith("#"))
    _etcd_env_is_mutual_tls(env, "member.env.example")
    assert env["ETCD_ADVERTISE_CLIENT_URLS"].startswith("https://")
    _known_etcd_flags(env)


def test_the_ha_dispatcher_unit_presents_the_etcd_client_certificate() -> None:
    """antfleet-dispatcher-ha: by default --etcd-ca, --etcd-cert and --etcd-key name
    gen_certs.sh's etcd files; the example journal is etcds://."""
    path = DEPLOY / "systemd" / "antfleet-dispatcher-ha.service"
    env = _environment(_unit(path))
    argv = shlex.split(env["ANTFLEET_ETCD_TLS"])
    opts = dict(zip(argv[::2], argv[1::2], strict=True))
    assert {k: v.rsplit("/", 1)[1] for k, v in opts.items()} == {
        "--etcd-ca": "etcd-ca.pem", "--etcd-cert": "etcd-client.pem",
        "--etcd-key": "etcd-client.key"}
    assert "#   ANTFLEET_ETCD=etcds://" in path.read_text()
    assert env["ANTFLEET_ETCD_AUTH"] == ""  # etcd users: optional, set in antfleet.env


def test_compose_ha_runs_etcd_and_the_dispatchers_over_mutual_tls() -> None:
    """compose-ha.yaml: every member on mutual TLS; the dispatchers on etcds:// with the
    etcd CA and client certificate; members mount only the etcd files."""
    import yaml

    doc = yaml.safe_load((DEPLOY / "compose-ha.yaml").read_text())
    services = doc["services"]
    members = [s for s in services if s.startswith("etcd-")]
    assert len(members) == 3
    for name in members:
        env = services[name]["environment"]
        _etcd_env_is_mutual_tls(env, name)
        assert env["ETCD_ADVERTISE_CLIENT_URLS"] == f"https://{name}:2379"
        mounts = [v.split(":")[-2] for v in services[name]["volumes"][1:]]
        assert sorted(mounts) == sorted(f"/etc/antfleet/certs/{n}"
                                        for n in ("etcd-ca.pem", "etcd.pem", "etcd.key"))
    for name in ("dispatcher-1", "dispatcher-2"):
        args = build_parser().parse_args(services[name]["command"])
        assert args.journal.startswith("etcds://") and args.standby
        assert (args.etcd_ca, args.etcd_cert, args.etcd_key) == tuple(
            f"/etc/antfleet/certs/{n}" for n in ("etcd-ca.pem", "etcd-client.pem",
                                                 "etcd-client.key"))
