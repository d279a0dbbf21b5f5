"""The recorder core: bus samples in, an MCAP run out, written to any `IO[bytes]`.

Layout of a run file (what the reader and analysis rely on):

- Each bus key is its own topic (`antfleet/<fleet>/robots/r1/state`, ...), `json`
  messages whose `jsonschema` schema is `model_json_schema()` of the model
  `schemas.registry.model_for_key` gives for the key (schema name `antfleet.<Model>`).
  Keys under the prefix that the contract does not know are recorded schema-less
  (`json` if the payload parses as JSON). A payload that is not JSON at all is
  kept byte for byte on a second channel of the same topic with message encoding
  `application/octet-stream`, so nothing received is lost.
- Liveliness: a token appearing or vanishing is a message on the token's own key
  (e.g. `antfleet/<fleet>/robots/r1/alive`) with the small schema of
  `LivelinessChange` (`{"alive": bool, "stamp": fleet seconds or null}`). Token keys
  never carry data publications, so the topic is free, and a glob such as
  `robots/*/alive` finds them next to the robot's other topics.
- `log_time` = receive time, Unix ns. `publish_time` = the message's own `stamp`
  (fleet seconds) in ns, i.e. FLEET time, not Unix time; a payload without a
  stamp gets `publish_time = log_time`. The fleet clock is written as metadata
  (`fleet_clock`) once known, so either time can be converted into the other.
- Metadata `antfleet`: software version, fleet name, fleet config and map spec (JSON);
  `map`: name, size and stations of the first map message; `fleet_clock`: epoch, speed.
- Derived Foxglove channels under `/foxglove/...` (see `fleetlog.foxglove`).
- Small zstd chunks plus `flush()` (closes the open chunk and flushes the stream)
  bound what a crash loses to the messages since the last flush.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import partial
from typing import IO, Any, Literal

from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer
from pydantic import BaseModel

from antfleet import __version__
from fleetlog.errors import RecorderError
from fleetlog.foxglove import FoxgloveDeriver, schema_bytes
from schemas.common import FleetSeconds, StrictModel
from schemas.config import FleetConfig
from schemas.fleet import FleetClock
from schemas.keys import ParsedKey, parse_key
from schemas.registry import model_for_key

PROFILE = ""  # no ROS profile: plain JSON messages
LIBRARY = f"antfleet-recorder/{__version__}"
CHUNK_SIZE = 64 * 1024
RAW_ENCODING = "application/octet-stream"
LIVELINESS_SCHEMA = "antfleet.LivelinessChange"


class LivelinessChange(StrictModel):
    """A liveliness token appeared (`alive`) or vanished; `stamp` is fleet time if known."""

    alive: bool
    stamp: FleetSeconds | None = None


def schema_name(model: type[BaseModel]) -> str:
    return f"antfleet.{model.__name__}"


@dataclass
class RecordStats:
    """What was written to the file, per topic: bus keys, liveliness keys and the derived
    `/foxglove/...` topics alike, so `total` and `len(messages)` are the file's message and
    topic counts (what `antfleet log info` reads back). `raw` (payloads that were not JSON)
    and `derived` are parts of `total`; `bytes_in` is the bus payload bytes received."""

    messages: Counter[str] = field(default_factory=Counter)
    raw: int = 0
    derived: int = 0
    bytes_in: int = 0

    @property
    def total(self) -> int:
        return sum(self.messages.values())

    @property
    def bus(self) -> int:
        """Messages received from the bus (data and liveliness), i.e. not derived."""
        return self.total - self.derived


class RunWriter:
    """Writes bus samples to an MCAP stream; call `close()` to write the summary and footer."""

    def __init__(
        self,
        out: IO[bytes],
        *,
        fleet: str = "default",
        config: FleetConfig | None = None,
        clock: FleetClock | None = None,
        chunk_size: int = CHUNK_SIZE,
        foxglove: bool = True,
        compression: CompressionType = CompressionType.ZSTD,
    ) -> None:
        self._out = out
        self._writer = Writer(out, chunk_size=chunk_size, compression=compression)
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple[str, str], int] = {}
        self._kinds: dict[str, ParsedKey | Literal[False]] = {}
        self._clock = clock
        footprints = {r.robot_id: r.footprint for r in config.robots} if config else {}
        self._deriver = FoxgloveDeriver(footprints) if foxglove else None
        self.stats = RecordStats()
        self._closed = False
        self._map_noted = False
        meta = {
            "version": __version__, "fleet": fleet,
            "started_unix_ns": str(time.time_ns()),
            "config": config.model_dump_json() if config else "",
            "map_spec": config.map.model_dump_json() if config else "",
            "time_convention": "log_time=receive unix ns; publish_time=message stamp, fleet ns",
        }
        self._writer.add_metadata("antfleet", meta)
        if clock is not None:
            self._write_clock(clock)

    @property
    def clock(self) -> FleetClock | None:
        return self._clock

    # -- channels -------------------------------------------------------------

    def _schema_id(self, name: str, data: bytes) -> int:
        sid = self._schemas.get(name)
        if sid is None:
            sid = self._writer.register_schema(name, SchemaEncoding.JSONSchema, data)
            self._schemas[name] = sid
        return sid

    def _channel(self, topic: str, encoding: str, schema: str | None = None,
                 schema_data: Callable[[], bytes] | None = None,
                 meta: Mapping[str, str] | None = None) -> int:
        # Looked up per message: schema data is only built when a channel is new.
        cid = self._channels.get((topic, encoding))
        if cid is None:
            sid = self._schema_id(schema, schema_data() if schema_data else b"") if schema else 0
            cid = self._writer.register_channel(topic, encoding, sid, dict(meta or {}))
            self._channels[(topic, encoding)] = cid
        return cid

    def _typed_channel(self, topic: str) -> int:
        cid = self._channels.get((topic, MessageEncoding.JSON))
        if cid is not None:
            return cid
        model = model_for_key(topic)
        if model is None:
            return self._channel(topic, MessageEncoding.JSON)
        return self._channel(topic, MessageEncoding.JSON, schema_name(model),
                             lambda: json.dumps(model.model_json_schema()).encode(),
                             {"model": model.__name__})

    # -- writing ----------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise RecorderError("the run file is already closed; no more messages can be written")

    def _add(self, cid: int, topic: str, log_time_ns: int, data: bytes, publish_ns: int) -> None:
        # The only place messages reach the file, so the stats count exactly what it holds.
        self._writer.add_message(cid, log_time_ns, data, publish_ns)
        self.stats.messages[topic] += 1

    def write_sample(self, key: str, payload: bytes, log_time_ns: int) -> None:
        """Record one publication on `key` received at `log_time_ns` (Unix ns)."""
        self._check_open()
        self.stats.bytes_in += len(payload)
        try:
            body = json.loads(payload)
        except ValueError:  # also UnicodeDecodeError: keep the bytes as they came
            self._add(self._channel(key, RAW_ENCODING), key, log_time_ns, payload, log_time_ns)
            self.stats.raw += 1
            return
        publish = log_time_ns
        if isinstance(body, dict):
            st = body.get("stamp")
            if isinstance(st, int | float) and not isinstance(st, bool) and 0 <= st < 1e9:
                publish = int(round(st * 1e9))
        self._add(self._typed_channel(key), key, log_time_ns, payload, publish)
        parsed = self._kinds.get(key)
        if parsed is None:
            parsed = self._kinds[key] = parse_key(key) or False
        if parsed is False:
            return
        if parsed.kind == "fleet_status" and self._clock is None and isinstance(body, dict):
            self._learn_clock(body)
        elif parsed.kind == "map" and not self._map_noted and isinstance(body, dict):
            self._note_map(body)
        if self._deriver is not None:
            for d in self._deriver.derive(parsed.kind, body, log_time_ns):
                cid = self._channel(d.topic, MessageEncoding.JSON, d.schema,
                                    partial(schema_bytes, d.schema))
                self._add(cid, d.topic, log_time_ns, json.dumps(d.body).encode(), log_time_ns)
                self.stats.derived += 1

    def write_liveliness(self, key: str, alive: bool, log_time_ns: int) -> None:
        """Record a liveliness token on `key` appearing (`alive`) or vanishing."""
        self._check_open()
        fleet_t = None
        if self._clock is not None:
            fleet_t = max(0.0, (log_time_ns / 1e9 - self._clock.epoch) * self._clock.speed)
        msg = LivelinessChange(alive=alive, stamp=fleet_t)
        cid = self._channel(
            key, MessageEncoding.JSON, LIVELINESS_SCHEMA,
            lambda: json.dumps(LivelinessChange.model_json_schema()).encode(),
            {"model": LivelinessChange.__name__})
        publish = int(round(fleet_t * 1e9)) if fleet_t is not None else log_time_ns
        self._add(cid, key, log_time_ns, msg.model_dump_json().encode(), publish)

    def _learn_clock(self, body: dict[str, Any]) -> None:
        try:
            clock = FleetClock.model_validate(body.get("clock"))
        except ValueError:  # pydantic's ValidationError: a bad status teaches nothing
            return
        self._clock = clock
        self._write_clock(clock)

    def _note_map(self, body: dict[str, Any]) -> None:
        # The grid itself is on the `map` topic; metadata says which map the run used.
        fields = ("name", "resolution", "width", "height", "origin_x", "origin_y")
        meta = {k: str(body[k]) for k in fields if k in body}
        meta["stations"] = json.dumps(body.get("stations", []))
        self._writer.add_metadata("map", meta)
        self._map_noted = True

    def _write_clock(self, clock: FleetClock) -> None:
        self._writer.add_metadata("fleet_clock", {"epoch": repr(clock.epoch),
                                                  "speed": repr(clock.speed)})

    def flush(self) -> None:
        """Close the open chunk and push everything to the OS, so a crash loses nothing so far."""
        self._check_open()
        # mcap's Writer only closes a chunk when it is full; its finaliser is private, so
        # reach it by its mangled name and fail loudly if a new mcap version renames it.
        finalize = getattr(self._writer, "_Writer__finalize_chunk", None)
        if finalize is None:
            raise RecorderError("this mcap version has no chunk finaliser; cannot flush")
        finalize()
        self._out.flush()

    def close(self) -> None:
        """Write the summary section and footer (the file is then complete and indexed)."""
        if self._closed:
            return
        self._writer.finish()
        self._out.flush()
        self._closed = True


__all__ = ["CHUNK_SIZE", "LIVELINESS_SCHEMA", "LivelinessChange", "RAW_ENCODING", "RecordStats",
           "RunWriter", "schema_name"]
