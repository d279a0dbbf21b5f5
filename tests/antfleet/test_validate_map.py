"""`antfleet validate map|config` loads the map the file names: missing or bad files are
problems naming the field and the path."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from antfleet.cli import main
from planner.grid import OccupancyGrid
from planner.rosmap import write_ros_map


def _ros_map(folder: Path, name: str = "site") -> Path:
    """A 4 m x 3 m walled room as map_server YAML + PGM in `folder`; returns the YAML."""
    occ = np.zeros((30, 40), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    folder.mkdir(parents=True, exist_ok=True)
    write_ros_map(OccupancyGrid(occ, 0.1, (0.0, 0.0), {}, name), folder / f"{name}.yaml")
    return folder / f"{name}.yaml"


def _spec(path: Path, body: str) -> Path:
    path.write_text(body)
    return path


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, list[str]]:
    code = main(list(argv))
    return code, capsys.readouterr().out.strip().splitlines()


def test_ros_map_with_its_image_is_ok(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A YAML beside its PGM, given relative to the spec file's folder, validates."""
    _ros_map(tmp_path / "maps")
    spec = _spec(tmp_path / "map.toml", '[map]\nkind = "ros"\nyaml = "maps/site.yaml"\n'
                 'stations = [{name = "a", x = 1.0, y = 1.0}]\n')
    assert _run(capsys, "validate", "map", str(spec)) == (0, ["OK"])


def test_missing_yaml_is_an_error_naming_it(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    """The bug: a spec naming a YAML that is not there used to print OK."""
    spec = _spec(tmp_path / "map.toml", '[map]\nkind = "ros"\nyaml = "nope.yaml"\n')
    code, lines = _run(capsys, "validate", "map", str(spec))
    assert code == 1 and len(lines) == 1
    assert lines[0].startswith("map.yaml: ") and str(tmp_path / "nope.yaml") in lines[0]
    assert "No such file" in lines[0]


def test_missing_image_is_an_error_naming_it(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    """The image the YAML refers to must exist: the line names the YAML and the image."""
    yaml = _ros_map(tmp_path)
    yaml.with_suffix(".pgm").unlink()
    spec = _spec(tmp_path / "map.json", json.dumps({"map": {"kind": "ros", "yaml": str(yaml)}}))
    code, lines = _run(capsys, "validate", "map", str(spec))
    assert code == 1 and len(lines) == 1
    assert lines[0] == (f"map.yaml: {yaml}: image {yaml.with_suffix('.pgm')}: "
                        "cannot read (No such file or directory)")


def test_unreadable_image_is_an_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """An image path that cannot be read as a file (here a folder) is a problem."""
    yaml = _ros_map(tmp_path)
    yaml.with_suffix(".pgm").unlink()
    yaml.with_suffix(".pgm").mkdir()
    spec = _spec(tmp_path / "map.toml", f'[map]\nkind = "ros"\nyaml = "{yaml.name}"\n')
    code, lines = _run(capsys, "validate", "map", str(spec))
    assert code == 1 and lines[0].startswith("map.yaml: ") and "cannot read" in lines[0]


@pytest.mark.parametrize(
    ("yaml_text", "needle"),
    [
        ("image: site.pgm\nresolution: 0.1\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
         "occupied_thresh: 0.65\n", "missing field(s) free_thresh"),
        ("image: site.png\nresolution: 0.1\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
         "occupied_thresh: 0.65\nfree_thresh: 0.196\n", "not a PGM file"),
    ],
)
def test_bad_yaml_contents_name_the_field(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                          yaml_text: str, needle: str) -> None:
    """A YAML lacking a key, or pointing at a non-PGM image, is one line under map.yaml."""
    _ros_map(tmp_path)
    (tmp_path / "site.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    (tmp_path / "site.yaml").write_text(yaml_text)
    spec = _spec(tmp_path / "map.toml", '[map]\nkind = "ros"\nyaml = "site.yaml"\n')
    code, lines = _run(capsys, "validate", "map", str(spec))
    assert code == 1 and len(lines) == 1
    assert lines[0].startswith("map.yaml: ") and needle in lines[0]


def test_movingai_map_ok_and_missing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A MovingAI file validates; a missing one is a problem under map.path."""
    (tmp_path / "room.map").write_text("type octile\nheight 2\nwidth 3\nmap\n...\n.@.\n")
    spec = _spec(tmp_path / "map.toml", '[map]\nkind = "movingai"\npath = "room.map"\n')
    assert _run(capsys, "validate", "map", str(spec)) == (0, ["OK"])
    (tmp_path / "room.map").unlink()
    code, lines = _run(capsys, "validate", "map", str(spec))
    assert code == 1 and lines[0].startswith(f"map.path: {tmp_path / 'room.map'}: cannot read")


def test_warehouse_layout_that_does_not_fit(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    """Generator problems name the parameter under map.; field problems stay as they were."""
    spec = _spec(tmp_path / "map.toml", '[map]\nkind = "warehouse"\nshelf_rows = 30\n')
    code, lines = _run(capsys, "validate", "map", str(spec))
    assert code == 1 and len(lines) == 1 and lines[0].startswith("map.shelf_rows: ")
    spec.write_text('[map]\nkind = "warehouse"\nshelf_rows = -1\n')
    code, lines = _run(capsys, "validate", "map", str(spec))
    assert code == 1 and lines[0].startswith("map.warehouse.shelf_rows: ")


def test_config_map_files_are_checked(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`validate config` loads the config's map from the config's folder, as the dispatcher."""
    cfg = _spec(tmp_path / "fleet.toml", '[map]\nkind = "ros"\nyaml = "site.yaml"\n'
                '[[robots]]\nrobot_id = "r1"\nstart = {x = 1.0, y = 1.0, theta = 0.0}\n')
    code, lines = _run(capsys, "validate", "config", str(cfg))
    assert code == 1 and lines == [f"map.yaml: {tmp_path / 'site.yaml'}: cannot read "
                                   "(No such file or directory)"]
    _ros_map(tmp_path)
    assert _run(capsys, "validate", "config", str(cfg)) == (0, ["OK"])


def test_help_describes_the_formats(capsys: pytest.CaptureFixture[str]) -> None:
    """`validate map --help` states the YAML keys, image formats, .map header and stations."""
    assert main(["validate", "map", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    for needle in ("image, resolution", "origin", "negate", "occupied_thresh", "free_thresh",
                   "mode = trinary", "P5", "P2", "type octile", "height H", "width W",
                   "stations = [", "exist and be readable", "map.yaml"):
        assert needle in text, needle
