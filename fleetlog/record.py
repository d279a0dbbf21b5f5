"""The recorder core: bus samples in, an MCAP run out, written to any `IO[bytes]`.

Layout of a run file (what the reader and analysis rely on):

- Each bus key is its own topic (`antfleet/<fleet>/robots/r1/state`, ...), `json`
  messages whose `jsonschema` schema is `model_json_schema()` of the model
  `schemas.registry.model_for_key` gives for the key (schema name `antfleet.<Model>`).
  Keys under the prefix that the contract does not know are recorded schema-less
  (`json` if the payload parses as strict JSON). A payload that does not (not UTF-8,
  not JSON, NaN or a number out of float range, nested too deep for the parser, over
  `MAX_PARSE_BYTES`) is kept byte for byte on a second channel of the same topic with
  message encoding `application/octet-stream`, so nothing received is lost.
- Shared channels, so junk keys cannot make unbounded channels (`fleetlog.reader`
  presents their messages under their own keys, as if they had channels):
  - Every order status is on one channel per fleet, topic `antfleet/<fleet>/orders/*/status`
    (schema `antfleet.OrderStatus`, channel metadata `key_field=order_id`): the payload
    exactly as received, its key being the topic with `*` replaced by its `order_id`.
    Only a valid OrderStatus whose `order_id` names its own key goes there.
  - Everything else without a channel of its own is on the keyed channel, topic
    `antfleet/<fleet>/**`, message encoding `KEYED_ENCODING`: each message is one JSON
    line `{"key": ..., "encoding": "json" | "application/octet-stream"}` and then the
    payload bytes as received (`frame_keyed`/`unframe_keyed`). That is a status that does
    not name its key (or is not JSON), any key longer than `MAX_TOPIC_CHARS`, and any key
    once `MAX_TOPICS` topics have channels (keys of robots named in the fleet config
    always get theirs).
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
  `map`: name, size and stations of the first valid map message; `fleet_clock`: epoch,
  speed; `recorder`: what was lost or set aside (`RecordStats.as_metadata`), written at
  close and whenever it changes (the latest record wins).
- Derived Foxglove channels under `/foxglove/...` (see `fleetlog.foxglove`), only from
  keys with their own channel whose payload names the key's robot.
- Small zstd chunks plus `flush()` (closes the open chunk and flushes the stream)
  bound what a crash loses to the messages since the last flush.
"""

from __future__ import annotations

import json
import math
import time
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import lru_cache, partial
from typing import IO, Any

from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer
from pydantic import BaseModel

from fleetlog.errors import RecorderError
from fleetlog.foxglove import FoxgloveDeriver, schema_bytes
from schemas.common import FleetSeconds, Message, StrictModel
from schemas.config import FleetConfig
from schemas.errors import SchemaError
from schemas.fleet import FleetClock, FleetStatus, MapMessage
from schemas.keys import ROOT, ParsedKey, parse_key
from schemas.orders import OrderStatus
from schemas.registry import model_for_key
from schemas.version import VERSION

PROFILE = ""  # no ROS profile: plain JSON messages

LIBRARY = f"antfleet-recorder/{VERSION}"
CHUNK_SIZE = 64 * 1024
RAW_ENCODING = "application/octet-stream"
KEYED_ENCODING = "application/x-antfleet-keyed"
LIVELINESS_SCHEMA = "antfleet.LivelinessChange"
KEY_FIELD_META = "key_field"  # channel metadata: which payload field completes the key
STATUS_KEY_FIELD = "order_id"
MAX_TOPICS = 1024
"""Bus topics (data and liveliness keys) that get channels of their own, ~250 robots' worth;
later keys go to the keyed channel. Keys of robots named in the fleet config are exempt."""
MAX_TOPIC_CHARS = 256
"""Longer keys (the contract's longest is ~160) get no channel, cache or tally entry of their
own: 1024 channels named by 64 kB keys would be a summary of 64 MB."""
MAX_PARSE_BYTES = MapMessage.max_payload_bytes
"""Larger payloads (8 MiB: above the contract's largest message) are kept raw unparsed,
so one publication cannot hold the writer for seconds in the JSON parser."""
MAX_TALLIED_KEYS = 65_536
"""`RecordStats.messages` keys; beyond (or for keys over MAX_TOPIC_CHARS), messages of new
keys on a shared channel are tallied under the channel's topic, so junk keys cannot grow
the recorder's memory (`log info`, counting what the reader presents, still lists them)."""


class LivelinessChange(StrictModel):
    """A liveliness token appeared (`alive`) or vanished; `stamp` is fleet time if known."""

    alive: bool
    stamp: FleetSeconds | None = None


def schema_name(model: type[BaseModel]) -> str:
    return f"antfleet.{model.__name__}"


def _finite(text: str) -> float:
    x = float(text)
    if math.isinf(x):  # `1e999`: JSON's grammar allows it, no JSON reader can hold it
        raise ValueError(f"number out of range: {text[:40]}")
    return x


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not JSON")  # Python's json accepts NaN/Infinity; JSON does not


def parse_payload(payload: bytes) -> tuple[bool, Any]:
    """`(True, value)` if `payload` is strict JSON, else `(False, None)`; never raises.

    Strict: UTF-8 (`json.loads` would also guess UTF-16/32), no NaN/Infinity, numbers in
    float range, at most `MAX_PARSE_BYTES`. Anything the parser raises on hostile input
    (RecursionError for deep nesting, MemoryError, ValueError, ...) means "keep it raw".
    """
    if len(payload) > MAX_PARSE_BYTES:
        return False, None
    try:
        text = payload.decode("utf-8")
        return True, json.loads(text, parse_float=_finite, parse_constant=_no_constant)
    except Exception:  # a recorder has to outlive every payload it records
        return False, None


def frame_keyed(key: str, encoding: str, payload: bytes) -> bytes:
    """A keyed-channel message: a JSON header line naming key and encoding, then the payload."""
    head = json.dumps({"key": key, "encoding": encoding}, separators=(",", ":"))
    return head.encode() + b"\n" + payload  # json.dumps escapes newlines: the first one ends it


def unframe_keyed(data: bytes) -> tuple[str, str, bytes]:
    """`(key, encoding, payload)` of a keyed-channel message; ValueError if it is not one."""
    head, sep, payload = data.partition(b"\n")
    meta = json.loads(head) if sep else None
    if not (isinstance(meta, dict) and isinstance(meta.get("key"), str)
            and isinstance(meta.get("encoding"), str)):
        raise ValueError("not a keyed message")
    return meta["key"], meta["encoding"], payload


def status_topic(fleet: str) -> str:
    """The one channel topic of every order status of `fleet`."""
    return f"{ROOT}/{fleet}/orders/*/status"


def _parse_key(key: str) -> ParsedKey | None:
    return _parse_short_key(key) if len(key) <= MAX_TOPIC_CHARS else parse_key(key)


@lru_cache(maxsize=4096)  # bounded: junk keys only cost a regex match each
def _parse_short_key(key: str) -> ParsedKey | None:
    return parse_key(key)


@dataclass
class RecordStats:
    """What was written to the file, per topic: bus keys, liveliness keys and the derived
    `/foxglove/...` topics alike, so `total` and `len(messages)` are the file's message and
    topic counts (what `antfleet log info` reads back). `raw` (payloads that were not JSON),
    `keyed` (on the keyed channel) and `derived` are parts of `total`; `bytes_in` is the bus
    payload bytes received.

    Losses: `dropped` counts samples the recorder's queue had no room for, by topic class
    (key kind, e.g. `order_status`, or `other`); `failed` samples the writer raised on;
    `underived` messages recorded whose clock, map or Foxglove derivation raised."""

    messages: Counter[str] = field(default_factory=Counter)
    raw: int = 0
    derived: int = 0
    bytes_in: int = 0
    keyed: int = 0
    failed: int = 0
    underived: int = 0
    dropped: Counter[str] = field(default_factory=Counter)

    @property
    def total(self) -> int:
        return sum(self.messages.values())

    @property
    def bus(self) -> int:
        """Messages received from the bus (data and liveliness), i.e. not derived."""
        return self.total - self.derived

    @property
    def dropped_total(self) -> int:
        return sum(self.dropped.values())

    def as_metadata(self) -> dict[str, str]:
        """The `recorder` metadata record (MCAP metadata values are strings)."""
        return {"messages": str(self.total), "raw": str(self.raw), "keyed": str(self.keyed),
                "dropped": str(self.dropped_total),
                "dropped_by_class": json.dumps(dict(sorted(self.dropped.items()))),
                "failed": str(self.failed), "underived": str(self.underived)}

    def _losses(self) -> tuple[Any, ...]:
        return (self.keyed, self.failed, self.underived, sorted(self.dropped.items()))


class RunWriter:
    """Writes bus samples to an MCAP stream; call `close()` to write the summary and footer.

    `write_sample` records any payload (see `parse_payload`); it only raises once closed."""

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
        max_topics: int = MAX_TOPICS,
    ) -> None:
        self._out = out
        self._writer = Writer(out, chunk_size=chunk_size, compression=compression)
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._fleet = fleet
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple[str, str], int] = {}
        self._topics: set[str] = set()  # bus topics with channels of their own
        self._max_topics = max_topics
        self._robots = {r.robot_id for r in config.robots} if config else set()
        self._clock = clock
        footprints = {r.robot_id: r.footprint for r in config.robots} if config else {}
        self._deriver = FoxgloveDeriver(footprints) if foxglove else None
        self.stats = RecordStats()
        self._closed = False
        self._map_noted = False
        self._losses_written = self.stats._losses()
        meta = {
            "version": VERSION, "fleet": fleet,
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

    @property
    def keyed_topic(self) -> str:
        return f"{ROOT}/{self._fleet}/**"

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

    def _typed_channel(self, topic: str, model: type[BaseModel] | None,
                       meta: Mapping[str, str] | None = None) -> int:
        if model is None:
            return self._channel(topic, MessageEncoding.JSON)
        return self._channel(topic, MessageEncoding.JSON, schema_name(model),
                             lambda: json.dumps(model.model_json_schema()).encode(),
                             {"model": model.__name__, **(meta or {})})

    def _own(self, topic: str, parsed: ParsedKey | None, encoding: str,
             register: Callable[[], int]) -> int | None:
        """The channel of `topic` itself, or None once `max_topics` topics have theirs."""
        cid = self._channels.get((topic, encoding))
        if cid is not None:
            return cid
        if topic not in self._topics:
            expected = parsed is not None and parsed.entity in self._robots
            if (len(self._topics) >= self._max_topics and not expected) or \
                    len(topic) > MAX_TOPIC_CHARS:
                return None
            self._topics.add(topic)
        return register()

    def _data_channel(self, key: str, parsed: ParsedKey | None, ok: bool, body: Any,
                      payload: bytes) -> int | None:
        """Where a data sample goes: its own channel, the status channel, or None (keyed)."""
        if parsed is not None and parsed.kind == "order_status":
            # Shared, so junk order ids cannot make channels. Only valid statuses naming their
            # own key go there: the reader rebuilds the key from `order_id` (a shallow parse),
            # and the channel's schema is true of every message (anything else is keyed).
            if not (ok and isinstance(body, dict) and body.get(STATUS_KEY_FIELD) == parsed.entity
                    and _valid(OrderStatus, payload)):
                return None
            topic = status_topic(parsed.fleet)
            return self._own(topic, None, MessageEncoding.JSON, lambda: self._typed_channel(
                topic, OrderStatus, {KEY_FIELD_META: STATUS_KEY_FIELD}))
        if not ok:
            return self._own(key, parsed, RAW_ENCODING, lambda: self._channel(key, RAW_ENCODING))
        return self._own(key, parsed, MessageEncoding.JSON,
                         lambda: self._typed_channel(key, model_for_key(key)))

    # -- writing ----------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise RecorderError("the run file is already closed; no more messages can be written")

    def _add(self, cid: int, topic: str, log_time_ns: int, data: bytes, publish_ns: int,
             fold: str = "") -> None:
        # The only place messages reach the file, so the stats count exactly what it holds.
        self._writer.add_message(cid, log_time_ns, data, publish_ns)
        tally = self.stats.messages
        if fold and topic not in tally and (len(tally) >= MAX_TALLIED_KEYS
                                            or len(topic) > MAX_TOPIC_CHARS):
            topic = fold
        tally[topic] += 1

    def _add_keyed(self, key: str, encoding: str, payload: bytes, log_time_ns: int,
                   publish_ns: int) -> None:
        cid = self._channel(self.keyed_topic, KEYED_ENCODING, meta={"keyed": "1"})
        self._add(cid, key, log_time_ns, frame_keyed(key, encoding, payload), publish_ns,
                  fold=self.keyed_topic)
        self.stats.keyed += 1

    def write_sample(self, key: str, payload: bytes, log_time_ns: int) -> None:
        """Record one publication on `key` received at `log_time_ns` (Unix ns)."""
        self._check_open()
        self.stats.bytes_in += len(payload)
        ok, body = parse_payload(payload)
        encoding = MessageEncoding.JSON if ok else RAW_ENCODING
        publish = _stamp_ns(body, log_time_ns) if ok else log_time_ns
        if not ok:
            self.stats.raw += 1
        parsed = _parse_key(key)
        cid = self._data_channel(key, parsed, ok, body, payload)
        if cid is None:
            self._add_keyed(key, encoding, payload, log_time_ns, publish)
            return
        fold = status_topic(parsed.fleet) if parsed and parsed.kind == "order_status" else ""
        self._add(cid, key, log_time_ns, payload, publish, fold=fold)
        if ok and parsed is not None and isinstance(body, dict):
            self._use(parsed, body, payload, log_time_ns)

    def _use(self, parsed: ParsedKey, body: dict[str, Any], payload: bytes,
             log_time_ns: int) -> None:
        """Clock, map metadata and Foxglove messages from a recorded message. The message is
        in the file already, so whatever breaks here is counted (`underived`), not fatal."""
        try:
            if parsed.kind == "fleet_status" and self._clock is None:
                self._learn_clock(payload)
            elif parsed.kind == "map":
                grid = _drawable_map(payload)
                if grid is None:
                    return  # not a map Foxglove could be given (or worth noting)
                if not self._map_noted:
                    self._note_map(grid)
            elif parsed.kind in ("robot_state", "robot_plan") and \
                    body.get("robot_id") != parsed.entity:
                return  # it would draw another robot (and make it a plan channel): a lie
            if self._deriver is not None:
                for d in self._deriver.derive(parsed.kind, body, log_time_ns):
                    cid = self._channel(d.topic, MessageEncoding.JSON, d.schema,
                                        partial(schema_bytes, d.schema))
                    self._add(cid, d.topic, log_time_ns, json.dumps(d.body).encode(),
                              log_time_ns)
                    self.stats.derived += 1
        except Exception:
            self.stats.underived += 1

    def write_liveliness(self, key: str, alive: bool, log_time_ns: int) -> None:
        """Record a liveliness token on `key` appearing (`alive`) or vanishing."""
        self._check_open()
        fleet_t = None
        if self._clock is not None:
            fleet_t = max(0.0, (log_time_ns / 1e9 - self._clock.epoch) * self._clock.speed)
        data = LivelinessChange(alive=alive, stamp=fleet_t).model_dump_json().encode()
        publish = int(round(fleet_t * 1e9)) if fleet_t is not None else log_time_ns
        cid = self._own(key, _parse_key(key), MessageEncoding.JSON, lambda: self._channel(
            key, MessageEncoding.JSON, LIVELINESS_SCHEMA,
            lambda: json.dumps(LivelinessChange.model_json_schema()).encode(),
            {"model": LivelinessChange.__name__}))
        if cid is None:
            self._add_keyed(key, MessageEncoding.JSON, data, log_time_ns, publish)
        else:
            self._add(cid, key, log_time_ns, data, publish)

    def _learn_clock(self, payload: bytes) -> None:
        try:
            clock = FleetStatus.from_bytes(payload).clock
        except SchemaError:  # a status that is not a valid FleetStatus teaches nothing
            return
        self._clock = clock
        self._write_clock(clock)

    def _note_map(self, grid: MapMessage) -> None:
        # The grid itself is on the `map` topic; metadata says which map the run used.
        fields = ("name", "resolution", "width", "height", "origin_x", "origin_y")
        meta = {k: str(getattr(grid, k)) for k in fields}
        meta["stations"] = json.dumps([s.model_dump(mode="json") for s in grid.stations])
        self._writer.add_metadata("map", meta)
        self._map_noted = True

    def _write_clock(self, clock: FleetClock) -> None:
        self._writer.add_metadata("fleet_clock", {"epoch": repr(clock.epoch),
                                                  "speed": repr(clock.speed)})

    def write_stats(self, force: bool = False) -> None:
        """Write the `recorder` metadata record if the losses changed since the last one
        (the latest record wins), so a file cut by a crash still says what was lost."""
        self._check_open()
        losses = self.stats._losses()
        if force or losses != self._losses_written:
            self._writer.add_metadata("recorder", self.stats.as_metadata())
            self._losses_written = losses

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
        """Write the final `recorder` record, the summary and the footer (the file is then
        complete and indexed)."""
        if self._closed:
            return
        self.write_stats(force=True)
        self._writer.finish()
        self._out.flush()
        self._closed = True


def _stamp_ns(body: Any, default: int) -> int:
    """The message's fleet stamp in ns, if it has a plausible one."""
    if isinstance(body, dict):
        st = body.get("stamp")
        if isinstance(st, int | float) and not isinstance(st, bool) and 0 <= st < 1e9:
            return int(round(st * 1e9))
    return default


def _valid(model: type[Message], payload: bytes) -> bool:
    try:
        model.from_bytes(payload)
    except SchemaError:
        return False
    return True


def _drawable_map(payload: bytes) -> MapMessage | None:
    """The map if it is a valid MapMessage whose runs cover its grid exactly: a run total
    beyond width*height would have the Foxglove grid allocate it (10^12 cells) first."""
    try:
        grid = MapMessage.from_bytes(payload)
    except SchemaError:
        return None
    rle = grid.occupancy_rle
    if any(r < 0 for r in rle) or sum(rle) != grid.width * grid.height:
        return None
    return grid


__all__ = ["CHUNK_SIZE", "KEYED_ENCODING", "KEY_FIELD_META", "LIVELINESS_SCHEMA",
           "LivelinessChange", "MAX_PARSE_BYTES", "MAX_TOPICS", "MAX_TOPIC_CHARS",
           "RAW_ENCODING", "RecordStats", "RunWriter", "frame_keyed", "parse_payload",
           "schema_name", "status_topic", "unframe_keyed"]
