"""Derived Foxglove channels, so a run opens in Foxglove with the map, robots and plans.

The raw bus traffic keeps its own topics; these channels sit beside it under
`/foxglove/...` and use Foxglove's well-known schema names with JSON encoding
(bytes as base64, times as {sec, nsec}):

| topic | schema | from |
|---|---|---|
| `/foxglove/map` | foxglove.Grid | the `map` key (MapMessage, RLE occupancy) |
| `/foxglove/robots` | foxglove.SceneUpdate | first state of each robot: its footprint, |
| | | frame-locked to the robot's frame |
| `/foxglove/tf` | foxglove.FrameTransform | every robot state: `map` -> `<robot_id>` |
| `/foxglove/plans/<robot_id>` | foxglove.PosesInFrame | every plan: its waypoints in `map` |

The JSON Schemas below are written from the field lists of Foxglove's message
reference (https://docs.foxglove.dev/docs/visualization/message-schemas); only the
fields we emit are described. Derivation works on decoded JSON dicts, not models,
so a malformed payload yields no derived message instead of an error.
"""

from __future__ import annotations

import base64
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from schemas.config import Footprint

MAP_FRAME = "map"
MAP_TOPIC = "/foxglove/map"
ROBOTS_TOPIC = "/foxglove/robots"
TF_TOPIC = "/foxglove/tf"
PLAN_TOPIC_PREFIX = "/foxglove/plans/"
FREE, OCCUPIED = 0, 100  # ROS occupancy convention, which Foxglove's grid colour maps expect

_NUM = {"type": "number"}
_TIME = {"type": "object", "properties": {"sec": {"type": "integer", "minimum": 0},
                                          "nsec": {"type": "integer", "minimum": 0,
                                                   "maximum": 999_999_999}}}
_VEC3 = {"type": "object", "properties": {"x": _NUM, "y": _NUM, "z": _NUM}}
_QUAT = {"type": "object", "properties": {"x": _NUM, "y": _NUM, "z": _NUM, "w": _NUM}}
_POSE = {"type": "object", "properties": {"position": _VEC3, "orientation": _QUAT}}
_COLOR = {"type": "object", "properties": {"r": _NUM, "g": _NUM, "b": _NUM, "a": _NUM}}


def _obj(title: str, props: dict[str, Any]) -> dict[str, Any]:
    return {"title": title, "type": "object", "properties": props}


SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.Grid": _obj("foxglove.Grid", {
        "timestamp": _TIME, "frame_id": {"type": "string"}, "pose": _POSE,
        "column_count": {"type": "integer", "minimum": 0},
        "cell_size": {"type": "object", "properties": {"x": _NUM, "y": _NUM}},
        "row_stride": {"type": "integer", "minimum": 0},
        "cell_stride": {"type": "integer", "minimum": 0},
        "fields": {"type": "array", "items": {"type": "object", "properties": {
            "name": {"type": "string"}, "offset": {"type": "integer", "minimum": 0},
            "type": {"type": "integer"}}}},
        "data": {"type": "string", "contentEncoding": "base64"},
    }),
    "foxglove.SceneUpdate": _obj("foxglove.SceneUpdate", {
        "deletions": {"type": "array", "items": {"type": "object"}},
        "entities": {"type": "array", "items": _obj("foxglove.SceneEntity", {
            "timestamp": _TIME, "frame_id": {"type": "string"}, "id": {"type": "string"},
            "lifetime": _TIME, "frame_locked": {"type": "boolean"},
            "cubes": {"type": "array", "items": {"type": "object", "properties": {
                "pose": _POSE, "size": _VEC3, "color": _COLOR}}},
            "cylinders": {"type": "array", "items": {"type": "object", "properties": {
                "pose": _POSE, "size": _VEC3, "bottom_scale": _NUM, "top_scale": _NUM,
                "color": _COLOR}}},
            "texts": {"type": "array", "items": {"type": "object", "properties": {
                "pose": _POSE, "billboard": {"type": "boolean"}, "font_size": _NUM,
                "scale_invariant": {"type": "boolean"}, "color": _COLOR,
                "text": {"type": "string"}}}},
        })},
    }),
    "foxglove.FrameTransform": _obj("foxglove.FrameTransform", {
        "timestamp": _TIME, "parent_frame_id": {"type": "string"},
        "child_frame_id": {"type": "string"}, "translation": _VEC3, "rotation": _QUAT,
    }),
    "foxglove.PosesInFrame": _obj("foxglove.PosesInFrame", {
        "timestamp": _TIME, "frame_id": {"type": "string"},
        "poses": {"type": "array", "items": _POSE},
    }),
}

_PALETTE = [(0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16),
            (0.58, 0.4, 0.74), (0.55, 0.34, 0.29), (0.89, 0.47, 0.76), (0.5, 0.5, 0.5)]


@dataclass(frozen=True)
class Derived:
    """One derived message: topic, Foxglove schema name and the JSON-ready body."""

    topic: str
    schema: str
    body: dict[str, Any]


def occupancy_from_rle(rle: list[int], width: int, height: int) -> np.ndarray:
    """Boolean (height, width) grid from the MapMessage RLE (runs alternate free/occupied)."""
    runs = np.asarray(rle, dtype=np.int64)
    values = (np.arange(len(runs)) % 2).astype(bool)  # the first run is free
    flat = np.repeat(values, runs)
    if flat.size != width * height:
        raise ValueError(
            f"occupancy_rle covers {flat.size} cells, expected width*height = {width * height}"
        )
    return flat.reshape(height, width)


def stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def quat_z(theta: float) -> dict[str, float]:
    return {"x": 0.0, "y": 0.0, "z": math.sin(theta / 2), "w": math.cos(theta / 2)}


def _pose(x: float, y: float, theta: float, z: float = 0.0) -> dict[str, Any]:
    return {"position": {"x": x, "y": y, "z": z}, "orientation": quat_z(theta)}


@dataclass
class FoxgloveDeriver:
    """Turns decoded bus messages into Foxglove messages; keeps which robots it has drawn."""

    footprints: Mapping[str, Footprint] = field(default_factory=dict)
    default_footprint: Footprint = field(default_factory=Footprint)
    _drawn: set[str] = field(default_factory=set)

    def derive(self, kind: str, body: Any, log_time_ns: int) -> list[Derived]:
        """Derived messages for one decoded message of key kind `kind` (empty if none)."""
        if not isinstance(body, dict):
            return []
        try:
            if kind == "robot_state":
                return self._state(body, log_time_ns)
            if kind == "robot_plan":
                return [self._plan(body, log_time_ns)]
            if kind == "map":
                return [self._grid(body, log_time_ns)]
        except (KeyError, TypeError, ValueError):
            # A payload that does not match its model draws nothing; the raw message is kept.
            return []
        return []

    def _state(self, s: dict[str, Any], ns: int) -> list[Derived]:
        rid = str(s["robot_id"])
        pose = s["pose"]
        x, y, th = float(pose["x"]), float(pose["y"]), float(pose.get("theta", 0.0))
        out = [Derived(TF_TOPIC, "foxglove.FrameTransform", {
            "timestamp": stamp(ns), "parent_frame_id": MAP_FRAME, "child_frame_id": rid,
            "translation": {"x": x, "y": y, "z": 0.0}, "rotation": quat_z(th),
        })]
        if rid not in self._drawn:
            self._drawn.add(rid)
            out.append(Derived(ROBOTS_TOPIC, "foxglove.SceneUpdate",
                               self._robot_entity(rid, ns)))
        return out

    def _robot_entity(self, rid: str, ns: int) -> dict[str, Any]:
        fp = self.footprints.get(rid, self.default_footprint)
        r, g, b = _PALETTE[len(self._drawn) % len(_PALETTE)]
        color = {"r": r, "g": g, "b": b, "a": 0.8}
        entity: dict[str, Any] = {
            "timestamp": stamp(ns), "frame_id": rid, "id": rid, "frame_locked": True,
            "lifetime": {"sec": 0, "nsec": 0}, "cubes": [], "cylinders": [],
            "texts": [{"pose": _pose(0.0, 0.0, 0.0, 0.3), "billboard": True, "font_size": 14.0,
                       "scale_invariant": True, "color": {"r": 1.0, "g": 1.0, "b": 1.0, "a": 1.0},
                       "text": rid}],
        }
        if fp.shape == "circle":
            d = 2 * fp.radius
            entity["cylinders"].append({"pose": _pose(0.0, 0.0, 0.0, 0.1),
                                        "size": {"x": d, "y": d, "z": 0.2},
                                        "bottom_scale": 1.0, "top_scale": 1.0, "color": color})
        else:
            entity["cubes"].append({"pose": _pose(0.0, 0.0, 0.0, 0.1),
                                    "size": {"x": fp.length, "y": fp.width, "z": 0.2},
                                    "color": color})
        return {"deletions": [], "entities": [entity]}

    def _plan(self, p: dict[str, Any], ns: int) -> Derived:
        poses = [_pose(float(w["x"]), float(w["y"]), float(w["theta"])) for w in p["waypoints"]]
        return Derived(PLAN_TOPIC_PREFIX + str(p["robot_id"]), "foxglove.PosesInFrame",
                       {"timestamp": stamp(ns), "frame_id": MAP_FRAME, "poses": poses})

    def _grid(self, m: dict[str, Any], ns: int) -> Derived:
        w, h = int(m["width"]), int(m["height"])
        occ = occupancy_from_rle(list(m["occupancy_rle"]), w, h)
        cells = np.where(occ, OCCUPIED, FREE).astype(np.uint8)
        res = float(m["resolution"])
        return Derived(MAP_TOPIC, "foxglove.Grid", {
            "timestamp": stamp(ns), "frame_id": MAP_FRAME,
            "pose": _pose(float(m.get("origin_x", 0.0)), float(m.get("origin_y", 0.0)), 0.0),
            "column_count": w, "cell_size": {"x": res, "y": res},
            "row_stride": w, "cell_stride": 1,
            "fields": [{"name": "occupancy", "offset": 0, "type": 1}],  # 1 = UINT8
            "data": base64.b64encode(cells.tobytes()).decode("ascii"),
        })


def schema_bytes(name: str) -> bytes:
    return json.dumps(SCHEMAS[name]).encode()


__all__ = ["Derived", "FoxgloveDeriver", "MAP_TOPIC", "PLAN_TOPIC_PREFIX", "ROBOTS_TOPIC",
           "SCHEMAS", "TF_TOPIC", "occupancy_from_rle", "schema_bytes"]
