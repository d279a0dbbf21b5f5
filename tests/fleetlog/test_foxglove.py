"""Derived Foxglove channels: the map as a Grid, robots as scene entities, plans as poses."""

from __future__ import annotations

import base64
import math
from pathlib import Path

import numpy as np
import pytest

from fleetlog.foxglove import (
    MAP_TOPIC,
    ROBOTS_TOPIC,
    SCHEMAS,
    TF_TOPIC,
    occupancy_from_rle,
)
from fleetlog.reader import RunReader
from fleetlog.record import RunWriter
from schemas.config import FleetConfig, Footprint, RobotConfig
from schemas.robot import Pose2D, RobotMode, RobotState
from tests.fleetlog.samples import FLEET, KEYS, every_message, small_map

T0 = 1_700_000_000_000_000_000


def _keys_subset(body: object, schema: dict) -> None:
    """Every field we emit is described by the schema (recursively)."""
    if isinstance(body, dict):
        props = schema.get("properties")
        if props is None:
            return
        for k, v in body.items():
            assert k in props, f"{k} not in schema {schema.get('title', '')}"
            _keys_subset(v, props[k])
    elif isinstance(body, list):
        for v in body:
            _keys_subset(v, schema.get("items", {}))


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    cfg = FleetConfig(fleet=FLEET, robots=[
        RobotConfig(robot_id="r1", start=Pose2D(x=0, y=0)),
        RobotConfig(robot_id="r2", start=Pose2D(x=1, y=1),
                    footprint=Footprint(shape="circle", radius=0.25))])
    path = tmp_path_factory.mktemp("fox") / "run.mcap"
    with open(path, "wb") as fh:
        w = RunWriter(fh, fleet=FLEET, config=cfg)
        for i, (key, m) in enumerate(every_message()):
            w.write_sample(key, m.to_bytes(), T0 + i)
        for i in range(3):
            s = RobotState(stamp=5.0 + i, robot_id="r2", pose=Pose2D(x=1.0, y=i, theta=math.pi),
                           speed=0.0, mode=RobotMode.IDLE)
            w.write_sample(KEYS.robot_state("r2"), s.to_bytes(), T0 + 100 + i)
        w.close()
    return path


def test_map_becomes_a_grid(run: Path) -> None:
    """The RLE map turns into a UINT8 foxglove.Grid, row-major from the origin."""
    with RunReader(run) as r:
        (e,) = list(r.entries(MAP_TOPIC))
    assert e.schema == "foxglove.Grid"
    g = e.json()
    cells = np.frombuffer(base64.b64decode(g["data"]), dtype=np.uint8)
    m = small_map()
    assert (g["column_count"], g["row_stride"], g["cell_stride"]) == (m.width, m.width, 1)
    assert cells.tolist() == [0] * 5 + [100] + [0] * 6
    assert g["cell_size"] == {"x": 0.5, "y": 0.5}
    _keys_subset(g, SCHEMAS["foxglove.Grid"])


def test_robots_get_a_frame_and_a_footprint(run: Path) -> None:
    """Each state is a map->robot FrameTransform; each robot is drawn once with its footprint."""
    with RunReader(run) as r:
        tfs = [e.json() for e in r.entries(TF_TOPIC)]
        scene = [e.json() for e in r.entries(ROBOTS_TOPIC)]
    assert [t["child_frame_id"] for t in tfs] == ["r1", "r2", "r2", "r2"]
    q = tfs[1]["rotation"]
    assert (q["z"], q["w"]) == pytest.approx((1.0, 0.0), abs=1e-12)  # theta = pi
    ents = {u["entities"][0]["id"]: u["entities"][0] for u in scene}
    assert ents["r1"]["cubes"][0]["size"]["x"] == 0.6 and ents["r1"]["frame_locked"]
    assert ents["r2"]["cylinders"][0]["size"]["x"] == 0.5
    for u in scene:
        _keys_subset(u, SCHEMAS["foxglove.SceneUpdate"])
    _keys_subset(tfs[0], SCHEMAS["foxglove.FrameTransform"])


def test_plans_become_poses(run: Path) -> None:
    with RunReader(run) as r:
        (e,) = list(r.entries("/foxglove/plans/*"))
    body = e.json()
    assert e.topic == "/foxglove/plans/r1" and e.schema == "foxglove.PosesInFrame"
    assert [p["position"]["x"] for p in body["poses"]] == [0.0, 1.0]
    _keys_subset(body, SCHEMAS["foxglove.PosesInFrame"])


def test_bad_rle_is_named() -> None:
    with pytest.raises(ValueError, match="covers 3 cells, expected width\\*height = 4"):
        occupancy_from_rle([1, 2], 2, 2)
