"""Maps: the paper's warehouse generator, ROS map_server files, MovingAI grids, map messages."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest

from planner.errors import MapError
from planner.grid import OccupancyGrid
from planner.mapgen import EXTRA_GAP_M, generate_warehouse
from planner.mapmsg import (
    decode_rle,
    encode_rle,
    grid_from_map_message,
    roadmap_from_map_message,
    to_map_message,
)
from planner.maps import load_map, load_map_file
from planner.movingai import read_movingai
from planner.obstacles import build_obstacles, merge_cells
from planner.roadmap import Roadmap, build_roadmap
from planner.rosmap import read_ros_map, write_ros_map
from schemas.config import Footprint
from schemas.fleet import MapMessage
from schemas.mapspec import MovingAiMapSpec, RosMapSpec, StationSpec, WarehouseMapSpec
from tests.planner.conftest import MAPF_MAPS, brute_clearance

needs_mapf = pytest.mark.skipif(not MAPF_MAPS.is_dir(), reason="../shared/benchmarks is absent")


# --- grid ---------------------------------------------------------------------------------


def test_grid_copies_and_freezes_its_cells() -> None:
    """A grid copies the array it is given and cannot be written through."""
    occ = np.zeros((3, 4), dtype=bool)
    g = OccupancyGrid(occ, 0.5, (1.0, 2.0), {"a": (1.2, 2.2)}, "t")
    occ[0, 0] = True
    assert not g.occupied[0, 0]
    with pytest.raises(ValueError):
        g.occupied[0, 0] = True
    assert (g.rows, g.cols, g.width_m, g.height_m) == (3, 4, 2.0, 1.5)


def test_grid_cell_geometry_is_y_up() -> None:
    """Row 0 is the bottom: cell_of and center_of agree, is_free_point reads the right cell."""
    occ = np.zeros((4, 5), dtype=bool)
    occ[0, 4] = True  # bottom-right cell
    g = OccupancyGrid(occ, 0.5, (-1.0, 10.0))
    assert g.cell_of(1.3, 10.1) == (0, 4)
    assert g.center_of(0, 4) == (1.25, 10.25)
    assert not g.is_free_point(1.3, 10.1)
    assert g.is_free_point(1.3, 11.9)
    assert not g.is_free_point(-1.1, 10.1)  # off the map


def test_grid_and_roadmap_pickle(paper_grid: OccupancyGrid, paper_roadmap: Roadmap) -> None:
    """Grids and roadmaps pickle (for worker processes) and come back equal."""
    assert pickle.loads(pickle.dumps(paper_grid)) == paper_grid
    rm = pickle.loads(pickle.dumps(paper_roadmap))
    assert rm.grid == paper_grid and rm.stations == paper_roadmap.stations
    assert np.array_equal(rm.positions, paper_roadmap.positions)


def test_grid_rejects_bad_resolution() -> None:
    """A zero resolution is a MapError naming it."""
    with pytest.raises(MapError, match="resolution"):
        OccupancyGrid(np.zeros((2, 2), dtype=bool), 0.0)


# --- the paper's warehouse --------------------------------------------------------------


def test_paper_map_layout(paper_grid: OccupancyGrid) -> None:
    """20 m x 20 m at 0.1 m, walls all round, 8 shelves, 16 stations s01..s16 and 4 docks."""
    g = paper_grid
    assert (g.rows, g.cols, g.resolution) == (200, 200, 0.1)
    assert g.occupied[0].all() and g.occupied[-1].all()
    assert g.occupied[:, 0].all() and g.occupied[:, -1].all()
    assert sorted(g.stations) == [f"dock{i}" for i in range(1, 5)] + [
        f"s{i:02d}" for i in range(1, 17)
    ]
    assert len(merge_cells(g.occupied)) == 4 + 8  # walls (as merged runs) and shelves
    assert all(y < 2.0 for name, (_, y) in g.stations.items() if name.startswith("dock"))


def test_stations_have_room_to_turn(paper_grid: OccupancyGrid) -> None:
    """Each station and dock is free with more than a 0.6 x 0.4 m robot's turning radius."""
    pts = np.array(list(paper_grid.stations.values()))
    assert brute_clearance(paper_grid, pts).min() > Footprint().bounding_radius


def test_generator_is_seeded() -> None:
    """Same spec, same grid; another seed moves the extra obstacles."""
    a = generate_warehouse(WarehouseMapSpec(extra_obstacles=6, seed=1))
    b = generate_warehouse(WarehouseMapSpec(extra_obstacles=6, seed=1))
    c = generate_warehouse(WarehouseMapSpec(extra_obstacles=6, seed=2))
    assert a == b
    assert not np.array_equal(a.occupied, c.occupied)


def test_extra_obstacles_never_block_stations(paper_grid: OccupancyGrid) -> None:
    """Extra boxes add obstacles, keep their gap from stations, and the roadmap stays whole."""
    g = generate_warehouse(WarehouseMapSpec(extra_obstacles=10, seed=5))
    assert g.occupied.sum() > paper_grid.occupied.sum()
    assert dict(g.stations) == dict(paper_grid.stations)
    added = g.occupied & ~paper_grid.occupied
    rr, cc = np.nonzero(added)
    centres = np.stack([(cc + 0.5) * 0.1, (rr + 0.5) * 0.1], axis=1)
    for x, y in g.stations.values():
        assert np.hypot(centres[:, 0] - x, centres[:, 1] - y).min() >= EXTRA_GAP_M
    rm = build_roadmap(g, Footprint())
    rm.check_connected()


@pytest.mark.parametrize(
    ("change", "param"),
    [
        ({"shelf_rows": 8}, "shelf_rows"),
        ({"shelves_per_row": 4}, "shelves_per_row"),
        ({"shelf_length_m": 9.0}, "shelves_per_row"),
        ({"aisle_m": 0.5}, "aisle_m"),
        ({"wall_m": 5.0, "width_m": 8.0}, "wall_m"),
        ({"extra_obstacles": 40}, "extra_obstacles"),
    ],
)
def test_layout_that_does_not_fit_names_parameter(change: dict[str, object], param: str) -> None:
    """A layout too big for the room is a MapError naming the parameter."""
    with pytest.raises(MapError, match=param):
        generate_warehouse(WarehouseMapSpec.model_validate(change))


def test_spec_stations_added_and_clash_rejected() -> None:
    """spec.stations join the generated ones; reusing a generated name is a MapError."""
    g = generate_warehouse(WarehouseMapSpec(stations=[StationSpec(name="pick", x=10.0, y=19.0)]))
    assert g.stations["pick"] == (10.0, 19.0)
    with pytest.raises(MapError, match="s01"):
        generate_warehouse(WarehouseMapSpec(stations=[StationSpec(name="s01", x=1.0, y=1.0)]))


def test_other_size_and_resolution() -> None:
    """A 30 m x 16 m map at 0.05 m cells with 3 rows of 3 shelves builds a connected roadmap."""
    spec = WarehouseMapSpec(width_m=30.0, height_m=16.0, resolution=0.05, shelf_rows=3,
                            shelves_per_row=3, stations_per_shelf=3)
    g = generate_warehouse(spec)
    assert (g.rows, g.cols) == (320, 600)
    assert len(g.stations) == 3 * 3 * 3 + 4
    build_roadmap(g, Footprint()).check_connected()


# --- obstacles --------------------------------------------------------------------------


def test_merged_boxes_cover_exactly_the_occupied_cells() -> None:
    """The merged rectangles are disjoint and cover exactly the True cells."""
    occ = np.random.default_rng(3).random((40, 50)) < 0.3
    cover = np.zeros(occ.shape, dtype=int)
    for r0, c0, r1, c1 in merge_cells(occ):
        cover[r0:r1, c0:c1] += 1
    assert np.array_equal(cover, occ.astype(int))


def test_fcl_obstacles_collide_and_measure() -> None:
    """The fcl manager reports collision and distance for a disc near a box."""
    from planner.obstacles import disc_object

    occ = np.zeros((20, 20), dtype=bool)
    occ[5:10, 5:10] = True  # x, y in [0.5, 1.0)
    obs = build_obstacles(OccupancyGrid(occ, 0.1), bounded=False)
    assert obs.collides(disc_object(0.75, 0.75, 0.1))
    assert not obs.collides(disc_object(1.5, 0.75, 0.1))
    assert obs.distance(disc_object(1.5, 0.75, 0.1)) == pytest.approx(0.4, abs=1e-4)  # GJK


# --- ROS map_server ---------------------------------------------------------------------


def _write_pgm_p2(path: Path, rows: list[list[int]], maxval: int = 255) -> None:
    lines = ["P2", "# test", f"{len(rows[0])} {len(rows)}", str(maxval)]
    lines += [" ".join(str(v) for v in row) for row in rows]
    path.write_text("\n".join(lines) + "\n")


def _write_yaml(path: Path, **fields: object) -> None:
    base: dict[str, object] = {
        "image": "m.pgm", "resolution": 0.05, "origin": "[-1.0, 2.5, 0.0]", "negate": 0,
        "occupied_thresh": 0.65, "free_thresh": 0.196,
    }
    base.update(fields)
    path.write_text("".join(f"{k}: {v}\n" for k, v in base.items() if v is not None))


def test_ros_map_round_trips(tmp_path: Path, paper_grid: OccupancyGrid) -> None:
    """write_ros_map then read_ros_map gives the same cells, resolution and origin."""
    g = OccupancyGrid(paper_grid.occupied, 0.1, (-3.5, 1.25), {}, "paper")
    write_ros_map(g, tmp_path / "paper.yaml")
    assert (tmp_path / "paper.pgm").read_bytes().startswith(b"P5")
    back = read_ros_map(tmp_path / "paper.yaml")
    assert back == g


def test_ros_image_top_row_is_map_top(tmp_path: Path) -> None:
    """The first image row becomes the top grid row; P2 is read."""
    _write_pgm_p2(tmp_path / "m.pgm", [[0, 254, 254], [254, 254, 254]])
    _write_yaml(tmp_path / "m.yaml")
    g = read_ros_map(tmp_path / "m.yaml")
    assert g.occupied.tolist() == [[False, False, False], [True, False, False]]
    assert g.origin == (-1.0, 2.5) and g.resolution == 0.05


def test_ros_thresholds_negate_and_modes(tmp_path: Path) -> None:
    """Trinary thresholds, unknown counted as occupied, negate flips, raw reads values."""
    # occ = (255 - p) / 255: 0 -> 1.0, 100 -> 0.61 (unknown), 200 -> 0.22 (unknown), 230 -> 0.1
    _write_pgm_p2(tmp_path / "m.pgm", [[0, 100, 200, 230, 255]])
    _write_yaml(tmp_path / "m.yaml")
    def cells() -> list[bool]:
        return [bool(v) for v in read_ros_map(tmp_path / "m.yaml").occupied[0]]

    assert cells() == [True, True, True, False, False]
    _write_yaml(tmp_path / "m.yaml", free_thresh=0.25, occupied_thresh=0.6)
    assert cells() == [True, True, False, False, False]
    _write_yaml(tmp_path / "m.yaml", negate=1)  # occ = p / 255
    assert cells() == [False, True, True, True, True]
    _write_yaml(tmp_path / "m.yaml", mode="scale")
    assert cells() == [True, True, True, False, False]
    _write_pgm_p2(tmp_path / "m.pgm", [[0, 100, 255]])
    _write_yaml(tmp_path / "m.yaml", mode="raw")
    assert cells() == [False, True, True]


def test_ros_16_bit_p5(tmp_path: Path) -> None:
    """A 16-bit binary PGM is scaled by its maxval."""
    header = b"P5\n2 1\n65535\n"
    (tmp_path / "m.pgm").write_bytes(header + np.array([0, 65535], dtype=">u2").tobytes())
    _write_yaml(tmp_path / "m.yaml")
    assert read_ros_map(tmp_path / "m.yaml").occupied.tolist() == [[True, False]]


@pytest.mark.parametrize(
    ("fields", "needle"),
    [
        ({"resolution": None}, "resolution"),
        ({"resolution": "fine"}, "resolution"),
        ({"resolution": -0.1}, "resolution"),
        ({"origin": "[0.0, 0.0, 0.5]"}, "yaw"),
        ({"origin": "[0.0, 0.0]"}, "origin"),
        ({"free_thresh": 0.9}, "free_thresh"),
        ({"occupied_thresh": None}, "occupied_thresh"),
        ({"negate": 3}, "negate"),
        ({"mode": "fuzzy"}, "mode"),
        ({"image": "missing.pgm"}, "missing.pgm"),
    ],
)
def test_bad_ros_yaml_names_field(tmp_path: Path, fields: dict[str, object], needle: str) -> None:
    """A bad or missing YAML field is a MapError naming it."""
    _write_pgm_p2(tmp_path / "m.pgm", [[0, 254]])
    _write_yaml(tmp_path / "m.yaml", **fields)
    with pytest.raises(MapError, match=needle):
        read_ros_map(tmp_path / "m.yaml")


def test_ros_rejects_non_pgm_and_garbage_lines(tmp_path: Path) -> None:
    """A PNG image or a line that is not `key: value` is a MapError."""
    (tmp_path / "m.png").write_bytes(b"\x89PNG\r\n")
    _write_yaml(tmp_path / "m.yaml", image="m.png")
    with pytest.raises(MapError, match="PGM"):
        read_ros_map(tmp_path / "m.yaml")
    (tmp_path / "m.yaml").write_text("image m.pgm\n")
    with pytest.raises(MapError, match=":1:"):
        read_ros_map(tmp_path / "m.yaml")


# --- MovingAI -----------------------------------------------------------------------------


def test_movingai_first_row_is_top(tmp_path: Path) -> None:
    """The first text row is the top; @ O T W block, . G S are free."""
    p = tmp_path / "tiny.map"
    p.write_text("type octile\nheight 2\nwidth 4\nmap\n@OTW\n.GS.\n")
    g = read_movingai(p, resolution=0.5)
    assert g.occupied.tolist() == [[False] * 4, [True] * 4]
    assert (g.width_m, g.height_m, g.name) == (2.0, 1.0, "tiny")


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("type octile\nheight 1\nwidth 2\nmap\n.x\n", "unknown cell"),
        ("type octile\nheight 2\nwidth 2\nmap\n..\n", "map rows"),
        ("type octile\nheight 1\nwidth 3\nmap\n..\n", "width is 3"),
        ("type hex\nheight 1\nwidth 1\nmap\n.\n", "octile"),
        ("type octile\nwidth 1\nmap\n.\n", "height"),
    ],
)
def test_bad_movingai_is_a_map_error(tmp_path: Path, text: str, needle: str) -> None:
    """Malformed .map files are MapErrors saying what is wrong."""
    p = tmp_path / "bad.map"
    p.write_text(text)
    with pytest.raises(MapError, match=needle):
        read_movingai(p)


@needs_mapf
@pytest.mark.parametrize("name", ["warehouse-10-20-10-2-1", "warehouse-20-40-10-2-1",
                                  "random-32-32-20"])
def test_movingai_benchmark_maps_load(name: str) -> None:
    """The shared MovingAI maps load with the header's size and some blocked cells."""
    path = MAPF_MAPS / f"{name}.map"
    g = read_movingai(path)
    lines = path.read_text().splitlines()
    h, w = int(lines[1].split()[1]), int(lines[2].split()[1])
    assert (g.rows, g.cols) == (h, w)
    assert 0 < g.occupied.sum() < h * w
    assert g.occupied[h - 1].tolist() == [ch in "@OTW" for ch in lines[4]]


# --- load_map ---------------------------------------------------------------------------


def test_load_map_dispatches_and_adds_stations(tmp_path: Path, paper_grid: OccupancyGrid) -> None:
    """Each spec kind loads, relative paths resolve against base_dir, stations are added."""
    assert load_map(WarehouseMapSpec()) == paper_grid
    write_ros_map(paper_grid, tmp_path / "w.yaml")
    ros = load_map(RosMapSpec(yaml="w.yaml", stations=[StationSpec(name="a", x=1.0, y=1.0)]),
                   tmp_path)
    assert np.array_equal(ros.occupied, paper_grid.occupied)
    assert dict(ros.stations) == {"a": (1.0, 1.0)}
    (tmp_path / "t.map").write_text("type octile\nheight 1\nwidth 2\nmap\n.@\n")
    mai = load_map(MovingAiMapSpec(path="t.map", resolution=2.0), tmp_path)
    assert mai.resolution == 2.0 and mai.occupied.tolist() == [[False, True]]
    with pytest.raises(MapError, match="cannot read"):
        load_map(RosMapSpec(yaml="nope.yaml"), tmp_path)


def test_load_map_file_reads_toml(tmp_path: Path) -> None:
    """A map spec file gives the grid and the roadmap spec; a bad field is a MapError."""
    p = tmp_path / "map.toml"
    p.write_text('[map]\nkind = "warehouse"\nshelf_rows = 2\n[roadmap]\nlattice_m = 0.4\n')
    grid, spec = load_map_file(p)
    assert len(grid.stations) == 2 * 2 * 2 + 4 and spec.lattice_m == 0.4
    p.write_text('[map]\nkind = "warehouse"\nshelf_rows = -1\n')
    with pytest.raises(MapError, match="shelf_rows"):
        load_map_file(p)


# --- map message --------------------------------------------------------------------------


def test_rle_round_trips() -> None:
    """RLE starts with a free run (0 when the first cell is occupied) and decodes back."""
    occ = np.random.default_rng(0).random((7, 9)) < 0.4
    occ[0, 0] = True
    runs = encode_rle(occ)
    assert runs[0] == 0 and sum(runs) == occ.size
    assert np.array_equal(decode_rle(runs, 7, 9), occ)
    with pytest.raises(MapError, match="occupancy_rle"):
        decode_rle(runs[:-1], 7, 9)


def test_map_message_round_trips(paper_grid: OccupancyGrid, paper_roadmap: Roadmap) -> None:
    """grid, stations, node positions and edges survive to_map_message and back over bytes."""
    msg = to_map_message(paper_grid, paper_roadmap, stamp=3.5)
    wire = MapMessage.from_bytes(msg.to_bytes())
    assert grid_from_map_message(wire) == paper_grid
    rm = roadmap_from_map_message(wire, Footprint())
    assert np.array_equal(rm.positions, paper_roadmap.positions)
    assert set(rm.graph.edges) == set(paper_roadmap.graph.edges)
    assert rm.stations == paper_roadmap.stations
    assert rm.lattice == pytest.approx(0.5)
    a, b = rm.station_node("dock1"), rm.station_node("s09")
    assert rm.shortest_path(a, b) == paper_roadmap.shortest_path(a, b)
