"""`up --ha` and `dispatcher --standby` on the command line, and the children `up --ha` plans."""

from __future__ import annotations

from pathlib import Path

import pytest

from antfleet.cli import main
from antfleet.etcd_local import EtcdMissing, etcd_exe
from antfleet.launcher import FleetProcesses, LaunchPlan, _group
from schemas.config import default_fleet


def test_flags_that_need_an_etcd_journal_are_refused_saying_so(
        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["dispatcher", "--standby"]) == 1
    assert "--standby needs an etcd journal" in capsys.readouterr().err
    assert main(["dispatcher", "--journal", "etcd://127.0.0.1:2379/"]) == 1
    assert "PREFIX must be" in capsys.readouterr().err
    assert main(["dispatcher", "--journal", "etcd://127.0.0.1/antfleet"]) == 1
    assert "is not HOST:PORT" in capsys.readouterr().err
    assert main(["up", "--etcd", "etcd://127.0.0.1:2379/x"]) == 1
    assert "give --ha too" in capsys.readouterr().err


def test_up_ha_plans_three_members_then_standby_dispatchers(tmp_path: Path) -> None:
    """Members first (on free loopback ports), every dispatcher with --standby on the
    members' journal; the dispatchers stop together, the members one by one."""
    try:
        etcd_exe()
    except EtcdMissing as exc:
        pytest.skip(str(exc))
    cfg = default_fleet(2)
    plan = LaunchPlan(config=cfg, config_path=tmp_path / "fleet.json", run_dir=tmp_path,
                      endpoint="tcp/127.0.0.1:1", embedded_router=True, ha=2)
    fleet = FleetProcesses(plan)
    names = [c.name for c in fleet.specs()]
    assert names == ["router", "etcd-1", "etcd-2", "etcd-3", "dispatcher", "dispatcher-2",
                     "r1", "r2"]
    url = fleet.journal_url
    assert url is not None and url.endswith("/antfleet")
    assert url.count("127.0.0.1:") == 3
    for c in fleet.specs()[4:6]:
        assert c.args[c.args.index("--journal") + 1].startswith("etcd://127.0.0.1:")
        assert "--standby" in c.args
    assert {_group("dispatcher-2"), _group("dispatcher")} == {"dispatcher"}
    assert _group("etcd-1") == "etcd-1"
