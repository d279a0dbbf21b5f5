"""`antfleet map`: the fleet map's stations and docks as the dispatcher loads them, and a PNG."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from antfleet.cli import build_parser, main
from planner.grid import OccupancyGrid
from planner.maps import load_map
from planner.roadmap import build_roadmap
from planner.rosmap import write_ros_map
from schemas.config import default_fleet

FLEET = """\
[map]
kind = "ros"
yaml = "maps/room.yaml"
stations = [{name = "pick", x = 1.0, y = 1.0}, {name = "dock1", x = 3.0, y = 2.0}]

[[robots]]
robot_id = "r1"
start = "dock1"

[[robots]]
robot_id = "r2"
start = "pick"
footprint = {shape = "circle", radius = 0.35}
"""


@pytest.fixture
def ros_fleet(tmp_path: Path) -> Path:
    """A fleet on a 4 m x 3 m walled ROS room, the YAML relative to the config's folder."""
    occ = np.zeros((30, 40), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    (tmp_path / "maps").mkdir()
    write_ros_map(OccupancyGrid(occ, 0.1, (0.0, 0.0), {}, "room"), tmp_path / "maps/room.yaml")
    (tmp_path / "fleet.toml").write_text(FLEET)
    return tmp_path / "fleet.toml"


def test_builtin_fleet_table(capsys: pytest.CaptureFixture[str]) -> None:
    """No --config: the built-in paper map, 16 stations and 4 docks, one row each."""
    assert main(["map"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].startswith("map warehouse: 20 x 20 m") and "16 stations, 4 docks" in lines[0]
    assert lines[1].split() == ["name", "kind", "x", "y", "node"]
    rows = {r.split()[0]: r.split() for r in lines[2:]}
    assert len(rows) == 20 and rows["dock1"][1] == "dock" and rows["s01"][1] == "station"


def test_json_matches_the_dispatchers_roadmap(capsys: pytest.CaptureFixture[str]) -> None:
    """--json lists name, kind, x, y, node; nodes are those of the dispatcher's roadmap."""
    assert main(["map", "--json"]) == 0
    places = json.loads(capsys.readouterr().out)
    cfg = default_fleet()
    grid = load_map(cfg.map)
    roadmap = build_roadmap(grid, cfg.robots[0].footprint, cfg.roadmap)
    assert [p["name"] for p in places][:5] == ["dock1", "dock2", "dock3", "dock4", "s01"]
    for p in places:
        assert set(p) == {"name", "kind", "x", "y", "node"}
        assert p["node"] == roadmap.station_node(p["name"])
        assert (p["x"], p["y"]) == grid.stations[p["name"]]
        assert p["kind"] == ("dock" if p["name"].startswith("dock") else "station")


def test_ros_config_and_png(ros_fleet: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A ROS map from a config: declared stations listed, the PNG written and non-empty."""
    png = ros_fleet.parent / "out" / "room.png"
    png.parent.mkdir()
    assert main(["map", "--config", str(ros_fleet), "--png", str(png), "--roadmap"]) == 0
    out = capsys.readouterr().out
    assert "map room: 4 x 3 m" in out and "1 stations, 1 docks" in out
    assert f"wrote {png}" in out
    assert png.stat().st_size > 1000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_missing_map_file_names_field_and_path(ros_fleet: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    """A config whose YAML is gone: one line naming the config, map.yaml and the path."""
    (ros_fleet.parent / "maps/room.yaml").unlink()
    assert main(["map", "--config", str(ros_fleet)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"antfleet map: {ros_fleet}: map.yaml: ")
    assert str(ros_fleet.parent / "maps/room.yaml") in err[0]


def test_bad_config_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A config field problem or a missing config file is one line, exit 1."""
    bad = tmp_path / "fleet.toml"
    bad.write_text('[[robots]]\nrobot_id = "r1"\nstart = "dock1"\npriority = -1\n')
    assert main(["map", "--config", str(bad)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(bad) in err[0] and "robots.0.priority" in err[0]
    assert main(["map", "--config", str(tmp_path / "none.toml")]) == 1
    assert "none.toml" in capsys.readouterr().err


def test_bad_png_use(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--roadmap needs --png; an unwritable --png path is one line naming the option."""
    assert main(["map", "--roadmap"]) == 1
    assert "--roadmap" in capsys.readouterr().err
    assert main(["map", "--png", str(tmp_path / "no" / "such" / "dir.png")]) == 1
    assert capsys.readouterr().err.startswith("antfleet map: --png: ")


def test_every_option_states_its_default() -> None:
    """Each option's help text says what happens without it."""
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    parser = sub.choices["map"]  # type: ignore[attr-defined]
    for action in parser._actions:
        if action.option_strings and action.dest != "help":
            assert "default" in (action.help or ""), action.dest
