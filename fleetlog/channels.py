"""Which channels a bus sample goes to and what is written on them: the one code path
behind the MCAP recorder (`fleetlog.record.RunWriter`) and the live Foxglove server
(`antfleet live`), so a live view and a run file show the same topics, schemas and bytes.

`FleetChannels.sample(key, payload, log_time_ns)` and `.liveliness(key, alive, log_time_ns)`
turn one input into an ordered list of items:

- `Out`: a channel (topic, message encoding, schema name and data, channel metadata;
  a channel is identified by topic and encoding) and one message on it (bytes, log and
  publish time). First the bus message itself (its own channel, the shared order status
  channel, a raw channel, or the keyed channel), then the derived `/foxglove/...` ones.
- `Note`: a metadata record for a run file (`map` for the first drawable map,
  `fleet_clock` when the clock is learnt from a `fleet/status`); a live stream skips them.

The layout these make is documented in `fleetlog.record`. Everything here works on
untrusted bytes: it never raises on a payload; a derivation that breaks is counted in
`underived` and the bus message is kept. Channels stay bounded (`MAX_TOPICS` topics, keys
over `MAX_TOPIC_CHARS` shared), whoever consumes them.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import lru_cache, partial
from typing import Any, Literal

from mcap.well_known import MessageEncoding
from pydantic import BaseModel

from fleetlog.foxglove import FoxgloveDeriver, schema_bytes
from schemas.common import FleetSeconds, Message, StrictModel
from schemas.config import FleetConfig
from schemas.errors import SchemaError
from schemas.fleet import FleetClock, FleetStatus, MapMessage
from schemas.keys import ROOT, ParsedKey, parse_key
from schemas.orders import OrderStatus
from schemas.registry import model_for_key

JSON_ENCODING = MessageEncoding.JSON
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

Role = Literal["bus", "keyed", "derived"]


class LivelinessChange(StrictModel):
    """A liveliness token appeared (`alive`) or vanished; `stamp` is fleet time if known."""

    alive: bool
    stamp: FleetSeconds | None = None


@dataclass(frozen=True, slots=True)
class Out:
    """One message on one channel. `schema_data` builds the schema's bytes and is only
    called when the consumer first sees the channel (topic, encoding)."""

    topic: str
    encoding: str
    schema: str | None  # schema name; None: a schema-less channel
    schema_data: Callable[[], bytes] | None
    metadata: Mapping[str, str] | None
    data: bytes
    log_time_ns: int
    publish_ns: int
    role: Role
    raw: bool = False  # a bus payload that was not strict JSON, kept byte for byte
    tally: str = ""  # the name a message count goes under: the bus key, else the topic
    fold: str = ""  # on a shared channel: the topic to count under once keys are too many

    @property
    def counted_as(self) -> str:
        return self.tally or self.topic


@dataclass(frozen=True, slots=True)
class Note:
    """A metadata record for a run file (MCAP metadata values are strings)."""

    name: str
    values: Mapping[str, str]


Item = Out | Note


def schema_name(model: type[BaseModel]) -> str:
    return f"antfleet.{model.__name__}"


@lru_cache(maxsize=64)  # one per model: the contract's handful, built once
def model_schema_bytes(model: type[BaseModel]) -> bytes:
    return json.dumps(model.model_json_schema()).encode()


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


def keyed_topic(fleet: str) -> str:
    """The one channel topic of everything without a channel of its own."""
    return f"{ROOT}/{fleet}/**"


def _parse_key(key: str) -> ParsedKey | None:
    return _parse_short_key(key) if len(key) <= MAX_TOPIC_CHARS else parse_key(key)


@lru_cache(maxsize=4096)  # bounded: junk keys only cost a regex match each
def _parse_short_key(key: str) -> ParsedKey | None:
    return parse_key(key)


class FleetChannels:
    """Bus samples of one fleet in, channel messages out (see the module docstring).

    Keeps what the layout depends on: the topics that have channels of their own (at most
    `max_topics`, robots of `config` always), the fleet clock (given, or learnt from the
    first valid `fleet/status`), whether the run's map was noted, and the Foxglove
    deriver's robots. Never raises on what it is given."""

    def __init__(self, fleet: str = "default", config: FleetConfig | None = None,
                 clock: FleetClock | None = None, foxglove: bool = True,
                 max_topics: int = MAX_TOPICS) -> None:
        self.fleet = fleet
        self.clock = clock
        self.underived = 0  # messages whose clock, map or Foxglove derivation raised
        self._topics: set[str] = set()  # bus topics with channels of their own
        self._max_topics = max_topics
        self._robots = {r.robot_id for r in config.robots} if config else set()
        footprints = {r.robot_id: r.footprint for r in config.robots} if config else {}
        self._deriver = FoxgloveDeriver(footprints) if foxglove else None
        self._map_noted = False

    @property
    def keyed_topic(self) -> str:
        return keyed_topic(self.fleet)

    # -- channels -------------------------------------------------------------

    def _own(self, topic: str, parsed: ParsedKey | None) -> bool:
        """Whether `topic` has (or may now have) channels of its own."""
        if topic in self._topics:
            return True
        expected = parsed is not None and parsed.entity in self._robots
        if (len(self._topics) >= self._max_topics and not expected) or \
                len(topic) > MAX_TOPIC_CHARS:
            return False
        self._topics.add(topic)
        return True

    def _keyed(self, key: str, encoding: str, payload: bytes, log_time_ns: int,
               publish_ns: int, raw: bool = False) -> Out:
        return Out(self.keyed_topic, KEYED_ENCODING, None, None, {"keyed": "1"},
                   frame_keyed(key, encoding, payload), log_time_ns, publish_ns, "keyed",
                   raw=raw, tally=key, fold=self.keyed_topic)

    def _bus_out(self, key: str, parsed: ParsedKey | None, ok: bool, body: Any,
                 payload: bytes, log_time_ns: int, publish_ns: int) -> Out:
        """The bus message on its own channel, the status channel, or the keyed one."""
        if parsed is not None and parsed.kind == "order_status":
            # Shared, so junk order ids cannot make channels. Only valid statuses naming their
            # own key go there: the reader rebuilds the key from `order_id` (a shallow parse),
            # and the channel's schema is true of every message (anything else is keyed).
            topic = status_topic(parsed.fleet)
            if ok and isinstance(body, dict) and body.get(STATUS_KEY_FIELD) == parsed.entity \
                    and _valid(OrderStatus, payload) and self._own(topic, None):
                return Out(topic, JSON_ENCODING, schema_name(OrderStatus),
                           partial(model_schema_bytes, OrderStatus),
                           {"model": OrderStatus.__name__, KEY_FIELD_META: STATUS_KEY_FIELD},
                           payload, log_time_ns, publish_ns, "bus", tally=key, fold=topic)
        elif self._own(key, parsed):
            if not ok:
                return Out(key, RAW_ENCODING, None, None, None, payload, log_time_ns,
                           publish_ns, "bus", raw=True)
            model = model_for_key(key)
            if model is None:
                return Out(key, JSON_ENCODING, None, None, None, payload, log_time_ns,
                           publish_ns, "bus")
            return Out(key, JSON_ENCODING, schema_name(model), partial(model_schema_bytes, model),
                       {"model": model.__name__}, payload, log_time_ns, publish_ns, "bus")
        encoding = JSON_ENCODING if ok else RAW_ENCODING
        return self._keyed(key, encoding, payload, log_time_ns, publish_ns, raw=not ok)

    # -- samples ----------------------------------------------------------------

    def sample(self, key: str, payload: bytes, log_time_ns: int) -> list[Item]:
        """What one publication on `key` received at `log_time_ns` (Unix ns) makes."""
        ok, body = parse_payload(payload)
        publish = _stamp_ns(body, log_time_ns) if ok else log_time_ns
        parsed = _parse_key(key)
        bus = self._bus_out(key, parsed, ok, body, payload, log_time_ns, publish)
        items: list[Item] = [bus]
        if bus.role == "bus" and ok and parsed is not None and isinstance(body, dict):
            self._use(parsed, body, payload, log_time_ns, items)
        return items

    def _use(self, parsed: ParsedKey, body: dict[str, Any], payload: bytes, log_time_ns: int,
             items: list[Item]) -> None:
        """Clock, map metadata and Foxglove messages from a message on a channel of its own
        (or the status channel), appended to `items`; whatever breaks is counted."""
        try:
            if parsed.kind == "fleet_status" and self.clock is None:
                self._learn_clock(payload, items)
            elif parsed.kind == "map":
                grid = _drawable_map(payload)
                if grid is None:
                    return  # not a map Foxglove could be given (or worth noting)
                if not self._map_noted:
                    items.append(_map_note(grid))
                    self._map_noted = True
            elif parsed.kind in ("robot_state", "robot_plan") and \
                    body.get("robot_id") != parsed.entity:
                return  # it would draw another robot (and make it a plan channel): a lie
            if self._deriver is not None:
                for d in self._deriver.derive(parsed.kind, body, log_time_ns):
                    items.append(Out(d.topic, JSON_ENCODING, d.schema,
                                     partial(schema_bytes, d.schema), None,
                                     json.dumps(d.body).encode(), log_time_ns, log_time_ns,
                                     "derived"))
        except Exception:  # the bus message is kept; a derivation may fail on any payload
            self.underived += 1

    def _learn_clock(self, payload: bytes, items: list[Item]) -> None:
        try:
            clock = FleetStatus.from_bytes(payload).clock
        except SchemaError:  # a status that is not a valid FleetStatus teaches nothing
            return
        self.clock = clock
        items.append(clock_note(clock))

    def liveliness(self, key: str, alive: bool, log_time_ns: int) -> list[Item]:
        """A liveliness token on `key` appearing (`alive`) or vanishing at `log_time_ns`."""
        fleet_t = None
        if self.clock is not None:
            fleet_t = max(0.0, (log_time_ns / 1e9 - self.clock.epoch) * self.clock.speed)
        data = LivelinessChange(alive=alive, stamp=fleet_t).model_dump_json().encode()
        publish = int(round(fleet_t * 1e9)) if fleet_t is not None else log_time_ns
        if not self._own(key, _parse_key(key)):
            return [self._keyed(key, JSON_ENCODING, data, log_time_ns, publish)]
        return [Out(key, JSON_ENCODING, LIVELINESS_SCHEMA,
                    partial(model_schema_bytes, LivelinessChange),
                    {"model": LivelinessChange.__name__}, data, log_time_ns, publish, "bus")]


def clock_note(clock: FleetClock) -> Note:
    return Note("fleet_clock", {"epoch": repr(clock.epoch), "speed": repr(clock.speed)})


def _map_note(grid: MapMessage) -> Note:
    # The grid itself is on the `map` topic; metadata says which map the run used.
    fields = ("name", "resolution", "width", "height", "origin_x", "origin_y")
    meta = {k: str(getattr(grid, k)) for k in fields}
    meta["stations"] = json.dumps([s.model_dump(mode="json") for s in grid.stations])
    return Note("map", meta)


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


__all__ = ["FleetChannels", "Item", "JSON_ENCODING", "KEYED_ENCODING", "KEY_FIELD_META",
           "LIVELINESS_SCHEMA", "LivelinessChange", "MAX_PARSE_BYTES", "MAX_TOPICS",
           "MAX_TOPIC_CHARS", "Note", "Out", "RAW_ENCODING", "STATUS_KEY_FIELD", "clock_note",
           "frame_keyed", "keyed_topic", "model_schema_bytes", "parse_payload", "schema_name",
           "status_topic", "unframe_keyed"]
