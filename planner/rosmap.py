"""ROS `map_server` maps: a YAML file beside a PGM image.

Reading follows map_server's image loader: a pixel p (scaled to 0..255) becomes
occ = (255 - p) / 255 (occ = p / 255 with `negate`); occ > occupied_thresh is
occupied, occ < free_thresh is free, anything between is unknown (trinary) or a
probability (scale). In `raw` mode the pixel itself is the occupancy value and only
0 is free. For planning, unknown and uncertain cells count as occupied. The first
image row is the TOP of the map, `origin` is the pose of its lower-left corner.

The YAML is the flat `key: value` form map_server writes; it is parsed here, so
there is no YAML dependency. PGM P5 (binary, 8 or 16 bit) and P2 (ASCII) are read;
P5 is written.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from planner.errors import MapError
from planner.grid import OccupancyGrid

MODES = ("trinary", "scale", "raw")
REQUIRED = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")
# What write_ros_map puts in the YAML (map_server's usual values).
WRITE_OCCUPIED_THRESH = 0.65
WRITE_FREE_THRESH = 0.196
_FREE_PIXEL, _OCCUPIED_PIXEL = 254, 0

_Value = str | float | list[str | float]


def _scalar(text: str) -> str | float:
    text = text.strip()
    if len(text) >= 2 and text[0] == text[-1] and text[0] in "'\"":
        return text[1:-1]
    try:
        return float(text)
    except ValueError:
        return text


def parse_flat_yaml(text: str, source: str = "<yaml>") -> dict[str, _Value]:
    """Parse map_server's flat YAML: `key: value` lines, `[a, b, c]` lists, `#` comments."""
    out: dict[str, _Value] = {}
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = re.sub(r"(^|\s)#.*$", "", raw).strip()
        if not line or line == "---":
            continue
        key, sep, value = line.partition(":")
        key, value = key.strip(), value.strip()
        if not sep or not key or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", key):
            raise MapError(f"{source}:{lineno}: expected 'key: value', got {raw.strip()!r}")
        if value.startswith("["):
            if not value.endswith("]"):
                raise MapError(f"{source}:{lineno}: {key}: unterminated list {value!r}")
            inner = value[1:-1].strip()
            out[key] = [_scalar(v) for v in inner.split(",")] if inner else []
        else:
            out[key] = _scalar(value)
    return out


def _number(meta: dict[str, _Value], key: str, source: str) -> float:
    v = meta[key]
    if not isinstance(v, float) or not math.isfinite(v):
        raise MapError(f"{source}: {key} must be a finite number (got {v!r})")
    return v


def _check_readable(path: Path, what: str) -> None:
    """MapError naming `what` and `path` unless `path` is a file that can be opened."""
    try:
        with path.open("rb"):
            pass
    except OSError as e:
        raise MapError(f"{what} {path}: cannot read ({e.strerror})") from None


def _read_pgm(path: Path) -> np.ndarray:
    """Pixels of a PGM image scaled to 0..255 (float), first row = top of the image."""
    try:
        data = path.read_bytes()
    except OSError as e:
        raise MapError(f"image {path}: cannot read ({e.strerror})") from None
    magic = data[:2]
    if magic not in (b"P5", b"P2"):
        raise MapError(f"image {path}: not a PGM file (P5 or P2); other formats are not supported")
    # header: magic, width, height, maxval, separated by whitespace and # comments
    fields: list[int] = []
    pos = 2
    while len(fields) < 3:
        while pos < len(data) and data[pos : pos + 1].isspace():
            pos += 1
        if data[pos : pos + 1] == b"#":
            while pos < len(data) and data[pos : pos + 1] not in (b"\n", b"\r"):
                pos += 1
            continue
        start = pos
        while pos < len(data) and data[pos : pos + 1].isdigit():
            pos += 1
        if start == pos:
            raise MapError(f"image {path}: malformed PGM header")
        fields.append(int(data[start:pos]))
    width, height, maxval = fields
    if width <= 0 or height <= 0 or not 0 < maxval < 65536:
        raise MapError(f"image {path}: bad PGM size {width}x{height} or maxval {maxval}")
    count = width * height
    if magic == b"P5":
        pos += 1  # exactly one whitespace byte ends the header
        dtype = np.dtype(">u2") if maxval > 255 else np.dtype(np.uint8)
        raw = np.frombuffer(data, dtype=dtype, count=-1, offset=pos)
        if raw.size < count:
            raise MapError(f"image {path}: {raw.size} pixels, expected {width}x{height}")
        pixels = raw[:count].astype(float)
    else:
        body = re.sub(rb"#[^\n]*", b"", data[pos:]).split()
        if len(body) < count:
            raise MapError(f"image {path}: {len(body)} pixels, expected {width}x{height}")
        pixels = np.array([int(v) for v in body[:count]], dtype=float)
    if pixels.max(initial=0) > maxval:
        raise MapError(f"image {path}: pixel value above maxval {maxval}")
    return (pixels * (255.0 / maxval)).reshape(height, width)


def read_ros_map(yaml_path: str | Path) -> OccupancyGrid:
    """Load a map_server map; MapError names the missing or bad field."""
    yaml_path = Path(yaml_path)
    src = str(yaml_path)
    try:
        text = yaml_path.read_text()
    except OSError as e:
        raise MapError(f"{src}: cannot read ({e.strerror})") from None
    meta = parse_flat_yaml(text, src)
    missing = [k for k in REQUIRED if k not in meta]
    if missing:
        raise MapError(f"{src}: missing field(s) {', '.join(missing)}")
    resolution = _number(meta, "resolution", src)
    if resolution <= 0:
        raise MapError(f"{src}: resolution must be positive (got {resolution:g})")
    origin = meta["origin"]
    if (
        not isinstance(origin, list)
        or len(origin) != 3
        or not all(isinstance(v, float) and math.isfinite(v) for v in origin)
    ):
        raise MapError(f"{src}: origin must be [x, y, yaw] numbers (got {origin!r})")
    ox, oy, yaw = (float(v) for v in origin)
    if abs(yaw) > 1e-9:
        raise MapError(f"{src}: origin yaw must be 0 (got {yaw:g}); rotated maps are not supported")
    negate_raw = meta["negate"]
    if negate_raw in (0.0, 1.0):
        negate = negate_raw == 1.0
    elif isinstance(negate_raw, str) and negate_raw.lower() in ("true", "false"):
        negate = negate_raw.lower() == "true"
    else:
        raise MapError(f"{src}: negate must be 0 or 1 (got {negate_raw!r})")
    occ_th = _number(meta, "occupied_thresh", src)
    free_th = _number(meta, "free_thresh", src)
    if not 0.0 <= free_th <= occ_th <= 1.0:
        raise MapError(
            f"{src}: need 0 <= free_thresh <= occupied_thresh <= 1 "
            f"(got free_thresh={free_th:g}, occupied_thresh={occ_th:g})"
        )
    mode = meta.get("mode", "trinary")
    if mode not in MODES:
        raise MapError(f"{src}: mode must be one of {', '.join(MODES)} (got {mode!r})")
    image = meta["image"]
    if not isinstance(image, str) or not image:
        raise MapError(f"{src}: image must be a file name (got {image!r})")
    image_path = Path(image) if Path(image).is_absolute() else yaml_path.parent / image
    _check_readable(image_path, f"{src}: image")

    pixels = _read_pgm(image_path)
    if negate:
        pixels = 255.0 - pixels
    if mode == "raw":
        free = np.rint(pixels) == 0
    else:
        occ = (255.0 - pixels) / 255.0
        # occ < free_thresh is free; everything else (occupied, unknown, scaled) blocks a robot
        free = occ < free_th
    return OccupancyGrid(~free[::-1], resolution, (ox, oy), {}, yaml_path.stem)


def write_ros_map(
    grid: OccupancyGrid, yaml_path: str | Path, image_name: str | None = None
) -> Path:
    """Write `grid` as map_server YAML + binary PGM (trinary); returns the image path."""
    yaml_path = Path(yaml_path)
    image_name = image_name or yaml_path.with_suffix(".pgm").name
    image_path = yaml_path.parent / image_name
    pixels = np.where(grid.occupied[::-1], _OCCUPIED_PIXEL, _FREE_PIXEL).astype(np.uint8)
    header = f"P5\n# antfleet map {grid.name}\n{grid.cols} {grid.rows}\n255\n".encode("ascii")
    image_path.write_bytes(header + pixels.tobytes())
    ox, oy = grid.origin
    yaml_path.write_text(
        f"image: {image_name}\n"
        f"resolution: {grid.resolution!r}\n"
        f"origin: [{ox!r}, {oy!r}, 0.0]\n"
        "negate: 0\n"
        f"occupied_thresh: {WRITE_OCCUPIED_THRESH}\n"
        f"free_thresh: {WRITE_FREE_THRESH}\n"
        "mode: trinary\n"
    )
    return image_path


__all__ = ["parse_flat_yaml", "read_ros_map", "write_ros_map"]
