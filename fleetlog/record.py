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
import time
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import IO, Any

from mcap.well_known import SchemaEncoding
from mcap.writer import CompressionType, Writer

from fleetlog.channels import (
    KEY_FIELD_META,
    KEYED_ENCODING,
    LIVELINESS_SCHEMA,
    MAX_PARSE_BYTES,
    MAX_TOPIC_CHARS,
    MAX_TOPICS,
    RAW_ENCODING,
    FleetChannels,
    Item,
    LivelinessChange,
    Note,
    Out,
    clock_note,
    frame_keyed,
    parse_payload,
    schema_name,
    status_topic,
    unframe_keyed,
)
from fleetlog.errors import RecorderError
from schemas.config import FleetConfig
from schemas.fleet import FleetClock
from schemas.version import VERSION

PROFILE = ""  # no ROS profile: plain JSON messages

LIBRARY = f"antfleet-recorder/{VERSION}"
CHUNK_SIZE = 64 * 1024
MAX_TALLIED_KEYS = 65_536
"""`RecordStats.messages` keys; beyond (or for keys over MAX_TOPIC_CHARS), messages of new
keys on a shared channel are tallied under the channel's topic, so junk keys cannot grow
the recorder's memory (`log info`, counting what the reader presents, still lists them)."""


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

    Which channels a sample goes to, and the bytes on them, come from
    `fleetlog.channels.FleetChannels` (shared with the live Foxglove server); this class
    registers them in the file, writes them and counts what it wrote. `write_sample`
    records any payload (see `parse_payload`); it only raises once closed."""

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
        self._layout = FleetChannels(fleet, config, clock, foxglove=foxglove,
                                     max_topics=max_topics)
        self.stats = RecordStats()
        self._closed = False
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
            self._write_note(clock_note(clock))

    @property
    def clock(self) -> FleetClock | None:
        return self._layout.clock

    @property
    def keyed_topic(self) -> str:
        return self._layout.keyed_topic

    # -- channels -------------------------------------------------------------

    def _schema_id(self, name: str, data: bytes) -> int:
        sid = self._schemas.get(name)
        if sid is None:
            sid = self._writer.register_schema(name, SchemaEncoding.JSONSchema, data)
            self._schemas[name] = sid
        return sid

    def _channel(self, out: Out) -> int:
        # Looked up per message: schema data is only built when a channel is new.
        cid = self._channels.get((out.topic, out.encoding))
        if cid is None:
            sid = 0
            if out.schema:
                sid = self._schema_id(out.schema, out.schema_data() if out.schema_data else b"")
            cid = self._writer.register_channel(out.topic, out.encoding, sid,
                                                dict(out.metadata or {}))
            self._channels[(out.topic, out.encoding)] = cid
        return cid

    # -- writing ----------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise RecorderError("the run file is already closed; no more messages can be written")

    def _add(self, out: Out) -> None:
        # The only place messages reach the file, so the stats count exactly what it holds.
        self._writer.add_message(self._channel(out), out.log_time_ns, out.data, out.publish_ns)
        tally, topic = self.stats.messages, out.counted_as
        if out.fold and topic not in tally and (len(tally) >= MAX_TALLIED_KEYS
                                                or len(topic) > MAX_TOPIC_CHARS):
            topic = out.fold
        tally[topic] += 1
        if out.role == "keyed":
            self.stats.keyed += 1
        elif out.role == "derived":
            self.stats.derived += 1

    def _write_note(self, note: Note) -> None:
        self._writer.add_metadata(note.name, dict(note.values))

    def _write(self, items: Iterable[Item]) -> None:
        for item in items:
            if isinstance(item, Note):
                self._write_note(item)
                continue
            if item.raw:
                self.stats.raw += 1
            self._add(item)
        self.stats.underived = self._layout.underived

    def write_sample(self, key: str, payload: bytes, log_time_ns: int) -> None:
        """Record one publication on `key` received at `log_time_ns` (Unix ns)."""
        self._check_open()
        self.stats.bytes_in += len(payload)
        self._write(self._layout.sample(key, payload, log_time_ns))

    def write_liveliness(self, key: str, alive: bool, log_time_ns: int) -> None:
        """Record a liveliness token on `key` appearing (`alive`) or vanishing."""
        self._check_open()
        self._write(self._layout.liveliness(key, alive, log_time_ns))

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


__all__ = ["CHUNK_SIZE", "KEYED_ENCODING", "KEY_FIELD_META", "LIVELINESS_SCHEMA",
           "LivelinessChange", "MAX_PARSE_BYTES", "MAX_TOPICS", "MAX_TOPIC_CHARS",
           "RAW_ENCODING", "RecordStats", "RunWriter", "frame_keyed", "parse_payload",
           "schema_name", "status_topic", "unframe_keyed"]
