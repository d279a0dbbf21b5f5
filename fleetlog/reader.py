"""The typed reader: a run's messages as pydantic models, by topic glob and time range.

A finished file is read through its summary and chunk index (only chunks that
hold a wanted topic in the time range are decompressed); a file without a
footer (the recorder was killed) is read by a linear scan up to the cut.
Nothing holds more than one chunk in memory.

Topic globs follow Zenoh's key-expression wildcards: `*` is one chunk, `**` any
number of chunks. A glob that starts with neither `antfleet/` nor `/` nor `**` is
relative to the fleet prefix, so `robots/*/state` means `antfleet/*/robots/*/state`.

Shared channels (see `fleetlog.record`): messages of the order-status channel and of the
keyed channel are presented under their own keys, with the payload as received, so
`entries("orders/o1/status")` and `messages(model=OrderStatus)` read them as if every key
had its channel; `channel_topics()` alone shows the file's channels as they are.

Times: `start_ns`/`end_ns` bound `log_time` (receive time, Unix ns, start
inclusive, end exclusive). `LogEntry.fleet_time` is the message stamp in fleet
seconds (the run's `publish_time`).
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from functools import lru_cache
from types import TracebackType
from typing import IO, Any, Literal, TypeVar, overload

from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.summary import Summary
from pydantic import BaseModel, ValidationError

from fleetlog.errors import LogFormatError
from fleetlog.record import (
    KEY_FIELD_META,
    KEYED_ENCODING,
    RAW_ENCODING,
    LivelinessChange,
    schema_name,
    unframe_keyed,
)
from fleetlog.scan import ScanReport, chunk_items, has_footer, open_run, scan_records
from schemas.keys import parse_key
from schemas.registry import model_for_key

M = TypeVar("M", bound=BaseModel)
OnInvalid = Literal["skip", "raise"]


MAX_LISTED_TOPICS = 200  # `format_info` lines: junk keys must not bury the rest


def absolute_glob(pattern: str) -> str:
    """A glob relative to the fleet prefix made absolute (`robots/*/state` ->
    `antfleet/*/robots/*/state`); absolute ones as they are."""
    if not pattern.startswith(("antfleet/", "/", "**")):
        return "antfleet/*/" + pattern
    return pattern


def glob_regex(pattern: str) -> re.Pattern[str]:
    """Compile a Zenoh-style topic glob (`*` one chunk, `**` any chunks) to a regex."""
    pattern = absolute_glob(pattern)
    lead = "/" if pattern.startswith("/") else ""
    toks = pattern[len(lead):].split("/")
    if toks == ["**"]:
        return re.compile(f"^{re.escape(lead)}.*$")
    out = lead
    for i, tok in enumerate(toks):
        if tok == "**":
            # `**` also matches zero chunks: `a/**/b` matches `a/b`, `a/**` matches `a`.
            out += "(?:[^/]+/)*" if i == 0 else "(?:/[^/]+)*"
            continue
        piece = re.escape(tok).replace(r"\*", "[^/]*")
        out += piece if i == 0 or (i == 1 and toks[0] == "**") else "/" + piece
    return re.compile(f"^{out}$")


def _chunk_regex(tok: str) -> re.Pattern[str]:
    return re.compile(re.escape(tok).replace(r"\*", "[^/]*"))


def globs_overlap(a: str, b: str) -> bool:
    """True if some key could match both globs (used to pick shared channels: their topic is
    the glob of the keys they hold). Errs on the side of True, never of False."""

    def chunks(x: list[str], y: list[str]) -> bool:
        if not x or not y:
            return all(t == "**" for t in x + y)
        if x[0] == "**":
            return chunks(x[1:], y) or chunks(x, y[1:])
        if y[0] == "**":
            return chunks(x, y[1:]) or chunks(x[1:], y)
        if "*" not in x[0] and "*" not in y[0]:
            same = x[0] == y[0]
        else:  # one chunk each: either is wild where the other is literal, or both are wild
            same = ("*" in y[0] or bool(_chunk_regex(x[0]).fullmatch(y[0]))) and (
                "*" in x[0] or bool(_chunk_regex(y[0]).fullmatch(x[0])))
        return same and chunks(x[1:], y[1:])

    return chunks(absolute_glob(a).split("/"), absolute_glob(b).split("/"))


def model_for_topic(topic: str) -> type[BaseModel] | None:
    """The model a topic of a run holds (bus models, or LivelinessChange for tokens)."""
    parsed = parse_key(topic)
    if parsed is not None and parsed.kind.endswith("_alive"):
        return LivelinessChange
    return model_for_key(topic)


@lru_cache(maxsize=4096)
def _cached_model(topic: str) -> type[BaseModel] | None:
    return model_for_topic(topic)


def presented_schema(key: str, encoding: str) -> str | None:
    """The schema name a key's own channel would have had (None for raw and unknown keys)."""
    model = _cached_model(key) if encoding != RAW_ENCODING else None
    return schema_name(model) if model is not None else None


@dataclass(frozen=True, slots=True)
class ChannelView:
    """How one channel's messages are presented: as they are, or under their own keys."""

    topic: str
    encoding: str
    schema: str | None
    key_field: str = ""  # a shared channel whose payloads name their key in this field
    keyed: bool = False  # the keyed channel: each message carries its key and encoding

    @classmethod
    def of(cls, ch: Channel, schema: Schema | None) -> ChannelView:
        return cls(ch.topic, ch.message_encoding, schema.name if schema else None,
                   ch.metadata.get(KEY_FIELD_META, ""), ch.message_encoding == KEYED_ENCODING)

    @property
    def shared(self) -> bool:
        return self.keyed or bool(self.key_field)

    def chosen(self, globs: list[str] | None, wanted: Callable[[str], bool]) -> bool:
        """Whether to read this channel for `globs` (None: all)."""
        if globs is None:
            return True
        if self.keyed:
            return True  # any key may be on it, whatever fleet its topic names
        if self.key_field:
            return any(globs_overlap(g, self.topic) for g in globs)
        return wanted(self.topic)

    def entry(self, log_time: int, publish_time: int, data: bytes) -> LogEntry:
        """The message as a LogEntry under its own key (a damaged shared message is
        presented raw under the channel's topic rather than lost)."""
        if not self.shared:
            return LogEntry(self.topic, log_time, publish_time, data, self.encoding, self.schema)
        try:
            if self.keyed:
                key, enc, payload = unframe_keyed(data)
                return LogEntry(key, log_time, publish_time, payload, enc,
                                presented_schema(key, enc))
            ident = json.loads(data)[self.key_field]
            if not isinstance(ident, str) or not ident or "/" in ident:
                raise ValueError(f"bad {self.key_field}")
            key = self.topic.replace("/*/", f"/{ident}/", 1)
            return LogEntry(key, log_time, publish_time, data, self.encoding, self.schema)
        except Exception:  # written by this package, so only damage gets here
            return LogEntry(self.topic, log_time, publish_time, data, RAW_ENCODING, None)


@dataclass(frozen=True, slots=True)
class LogEntry:
    """One recorded message: topic, times and the payload exactly as received."""

    topic: str
    log_time: int  # receive time, Unix ns
    publish_time: int  # message stamp: fleet ns for bus messages
    data: bytes
    encoding: str
    schema: str | None

    @property
    def fleet_time(self) -> float:
        return self.publish_time / 1e9

    @property
    def is_raw(self) -> bool:
        """True for a payload kept byte for byte because it was not JSON."""
        return self.encoding == RAW_ENCODING

    def json(self) -> Any:
        """The payload decoded as JSON (fast, unvalidated)."""
        return json.loads(self.data)

    def model(self) -> BaseModel | None:
        """The payload validated as its topic's model; None for unknown topics or raw payloads."""
        cls = _cached_model(self.topic)
        if cls is None or self.is_raw:
            return None
        return cls.model_validate_json(self.data)


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a run; `rate_hz` is its count over the whole run's duration."""

    topic: str
    count: int
    first_ns: int
    last_ns: int
    schema: str | None
    encodings: tuple[str, ...]
    rate_hz: float = 0.0


@dataclass
class TopicTally:
    """Accumulates per-topic counts and time ranges during one pass."""

    counts: dict[str, list[Any]] = field(default_factory=dict)

    def add(self, e: LogEntry) -> None:
        row = self.counts.get(e.topic)
        if row is None:
            self.counts[e.topic] = [1, e.log_time, e.log_time, e.schema, {e.encoding}]
        else:
            row[0] += 1
            if e.log_time < row[1]:
                row[1] = e.log_time
            if e.log_time > row[2]:
                row[2] = e.log_time
            row[4].add(e.encoding)

    def topics(self) -> dict[str, TopicInfo]:
        if not self.counts:
            return {}
        # Rates over the run's span: a topic sent twice in a burst is not "1 GHz".
        span = (max(r[2] for r in self.counts.values())
                - min(r[1] for r in self.counts.values())) / 1e9
        return {t: TopicInfo(t, r[0], r[1], r[2], r[3], tuple(sorted(r[4])),
                             r[0] / span if span > 0 else 0.0)
                for t, r in sorted(self.counts.items())}


@dataclass(frozen=True)
class RunInfo:
    """An `mcap info`-style summary of a run."""

    path: str
    size_bytes: int
    indexed: bool
    messages: int
    start_ns: int
    end_ns: int
    topics: dict[str, TopicInfo]
    metadata: dict[str, dict[str, str]]
    truncated_reason: str = ""

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9 if self.messages else 0.0


class RunReader:
    """Read a run file by topic glob and time range; use as a context manager."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = os.fspath(path)
        self._f: IO[bytes] = open_run(path)
        try:
            head = self._f.read(8)
            self._f.seek(0)
            if len(head) < 8 or head != b"\x89MCAP0\r\n":
                raise LogFormatError(f"{self.path}: not an MCAP file (bad magic)")
            self._summary = self._read_summary()
        except BaseException:
            self._f.close()
            raise
        self.scan_report = ScanReport()

    def _read_summary(self) -> Summary | None:
        if not has_footer(self._f):
            return None
        try:
            self._f.seek(0)
            summary = SeekingReader(self._f).get_summary()
        except McapError:
            return None  # footer magic present but summary unreadable: fall back to the scan
        if summary is None or not summary.chunk_indexes:
            return None
        return summary

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> RunReader:
        return self

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    @property
    def indexed(self) -> bool:
        """True if the file has a summary and chunk index (else reads are linear scans)."""
        return self._summary is not None

    def _scan(self) -> Iterator[Schema | Channel | Message | Metadata]:
        # Each iteration has its own handle, so iterations can be interleaved.
        self.scan_report = ScanReport()
        with open_run(self.path) as f:
            for rec in scan_records(f, self.scan_report, self.path):
                if isinstance(rec, Schema | Channel | Message | Metadata):
                    yield rec

    def _seeking(self, f: IO[bytes]) -> SeekingReader:
        f.seek(0)
        reader = SeekingReader(f)
        reader._summary = self._summary  # already read and checked in __init__
        return reader

    def metadata(self) -> dict[str, dict[str, str]]:
        """Metadata records by name (a later record of the same name wins)."""
        out: dict[str, dict[str, str]] = {}
        if self._summary is not None:
            for rec in self._seeking(self._f).iter_metadata():
                out[rec.name] = dict(rec.metadata)
        else:
            for r in self._scan():
                if isinstance(r, Metadata):
                    out[r.name] = dict(r.metadata)
        return out

    def channel_topics(self) -> list[str]:
        """Every topic with a channel (from the summary, or by a scan)."""
        if self._summary is not None:
            return sorted({c.topic for c in self._summary.channels.values()})
        return sorted({r.topic for r in self._scan() if isinstance(r, Channel)})

    def entries(
        self,
        topics: str | Iterable[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
        log_time_order: bool = True,
    ) -> Iterator[LogEntry]:
        """Messages whose topic matches any glob in `topics` (all if None).

        An indexed file yields them in log-time order, or in file order with
        `log_time_order=False` (about twice as fast: mcap's ordering heap dominates, and
        the recorder writes in receive order anyway). A scanned file is in file order."""
        if isinstance(topics, str):
            topics = [topics]
        globs = list(topics) if topics is not None else None
        regexes = [glob_regex(t) for t in globs] if globs is not None else None

        def wanted(topic: str) -> bool:
            return regexes is None or any(r.match(topic) for r in regexes)

        for v, log, pub, data in self._raw_entries(globs, wanted, start_ns, end_ns,
                                                   log_time_order):
            e = v.entry(log, pub, data)
            # A shared channel holds keys its topic does not name: those are filtered by key.
            if not v.shared or wanted(e.topic):
                yield e

    def _raw_entries(self, globs: list[str] | None, wanted: Callable[[str], bool],
                     start_ns: int | None, end_ns: int | None,
                     log_time_order: bool) -> Iterator[tuple[ChannelView, int, int, bytes]]:
        if self._summary is not None:
            summary = self._summary
            views = {c.id: ChannelView.of(c, summary.schemas.get(c.schema_id))
                     for c in summary.channels.values()}
            chosen = {cid for cid, v in views.items() if v.chosen(globs, wanted)}
            if not chosen:
                return
            if log_time_order:
                with open_run(self.path) as f:
                    topics_list = sorted({views[c].topic for c in chosen})
                    for _, channel, msg in self._seeking(f).iter_messages(
                            topics=topics_list if globs is not None else None,
                            starting_at=start_ns, ending_before=end_ns):
                        yield views[channel.id], msg.log_time, msg.publish_time, msg.data
            else:
                for cid, log, pub, data in self._indexed_file_order(summary, chosen, start_ns,
                                                                    end_ns):
                    yield views[cid], log, pub, data
            return
        schemas: dict[int, Schema] = {}
        keep: dict[int, ChannelView | None] = {}
        for rec in self._scan():
            if isinstance(rec, Message):
                v = keep.get(rec.channel_id)
                if v is None:
                    continue
                if start_ns is not None and rec.log_time < start_ns:
                    continue
                if end_ns is not None and rec.log_time >= end_ns:
                    continue
                yield v, rec.log_time, rec.publish_time, rec.data
            elif isinstance(rec, Channel):
                v = ChannelView.of(rec, schemas.get(rec.schema_id))
                keep[rec.id] = v if v.chosen(globs, wanted) else None
            elif isinstance(rec, Schema):
                schemas[rec.id] = rec

    def _indexed_file_order(self, summary: Summary, chosen: set[int], start_ns: int | None,
                            end_ns: int | None) -> Iterator[tuple[int, int, int, bytes]]:
        """(channel id, log time, publish time, data) of the chosen channels' messages, chunk
        by chunk in file order through the chunk index, parsed by `chunk_items`; chunks whose
        message index shows none of the chosen channels are not even read."""
        lo = -1 if start_ns is None else start_ns
        hi = 1 << 64 if end_ns is None else end_ns
        with open_run(self.path) as f:
            for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
                if ci.message_end_time < lo or ci.message_start_time >= hi:
                    continue
                if ci.message_index_offsets and chosen.isdisjoint(ci.message_index_offsets):
                    continue
                f.seek(ci.chunk_start_offset + 9)  # skip opcode and record length
                body = f.read(ci.chunk_length - 9)
                try:
                    items = chunk_items(body, validate_crc=False)
                except ValueError as exc:
                    raise LogFormatError(f"{self.path}: chunk at byte "
                                         f"{ci.chunk_start_offset}: {exc}") from None
                for it in items:
                    if isinstance(it, tuple) and it[0] in chosen and lo <= it[2] < hi:
                        yield it[0], it[2], it[3], it[4]

    @overload
    def messages(self, topics: str | Iterable[str] | None = ..., *, model: type[M],
                 start_ns: int | None = ..., end_ns: int | None = ...,
                 fleet_start: float | None = ..., fleet_end: float | None = ...,
                 on_invalid: OnInvalid = ...) -> Iterator[tuple[LogEntry, M]]: ...

    @overload
    def messages(self, topics: str | Iterable[str] | None = ..., *, model: None = ...,
                 start_ns: int | None = ..., end_ns: int | None = ...,
                 fleet_start: float | None = ..., fleet_end: float | None = ...,
                 on_invalid: OnInvalid = ...) -> Iterator[tuple[LogEntry, BaseModel]]: ...

    def messages(
        self,
        topics: str | Iterable[str] | None = None,
        *,
        model: type[BaseModel] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
        fleet_start: float | None = None,
        fleet_end: float | None = None,
        on_invalid: OnInvalid = "skip",
    ) -> Iterator[tuple[LogEntry, Any]]:
        """Validated models of the matching topics; topics without a model are skipped.

        `model` restricts to topics carrying that model; `fleet_start`/`fleet_end` bound
        the message stamp (fleet seconds, start inclusive, end exclusive). A payload that
        does not validate is skipped (`on_invalid="skip"`) or raises LogFormatError
        naming topic and time.
        """
        lo = -math.inf if fleet_start is None else fleet_start
        hi = math.inf if fleet_end is None else fleet_end
        for e in self.entries(topics, start_ns, end_ns):
            cls = _cached_model(e.topic)
            if cls is None or e.is_raw or (model is not None and cls is not model):
                continue
            if not lo <= e.fleet_time < hi:
                continue
            try:
                yield e, cls.model_validate_json(e.data)
            except ValidationError as exc:
                if on_invalid == "raise":
                    raise LogFormatError(
                        f"{self.path}: {e.topic} at log_time {e.log_time}: invalid "
                        f"{cls.__name__}: {exc.errors(include_url=False)[0]['msg']}") from None

    def info(self) -> RunInfo:
        """Topics, counts, rates and time range (one pass over the messages, no decoding)."""
        tally = TopicTally()
        for e in self.entries(log_time_order=False):
            tally.add(e)
        return self.info_from(tally)

    def info_from(self, tally: TopicTally) -> RunInfo:
        topics = tally.topics()
        n = sum(t.count for t in topics.values())
        return RunInfo(
            path=self.path, size_bytes=os.path.getsize(self.path), indexed=self.indexed,
            messages=n, start_ns=min((t.first_ns for t in topics.values()), default=0),
            end_ns=max((t.last_ns for t in topics.values()), default=0), topics=topics,
            metadata=self.metadata(),
            truncated_reason="" if self.indexed else self.scan_report.reason,
        )


def run_info(path: str | os.PathLike[str]) -> RunInfo:
    with RunReader(path) as r:
        return r.info()


def format_info(info: RunInfo, topics: bool = True) -> str:
    """Human-readable summary like `mcap info`; `topics=False` keeps only the topic count."""
    lines = [
        f"file:      {info.path} ({info.size_bytes} bytes, "
        f"{'indexed' if info.indexed else 'no footer: ' + info.truncated_reason})",
        f"messages:  {info.messages}",
        f"duration:  {info.duration_s:.3f} s",
    ]
    if info.messages:
        lines.append(f"start/end: {info.start_ns / 1e9:.3f} .. {info.end_ns / 1e9:.3f} (unix s)")
    shown = list(info.topics.values())[:MAX_LISTED_TOPICS] if topics else []
    width = max((len(t.topic) for t in shown), default=5)
    lines.append(f"topics:    {len(info.topics)}")
    for t in shown:
        lines.append(f"  {t.topic:<{width}}  {t.count:>8} msgs  {t.rate_hz:8.2f} Hz  "
                     f"{t.schema or '(no schema)'}")
    if len(shown) < len(info.topics) and topics:
        lines.append(f"  ... and {len(info.topics) - len(shown)} more topics")
    rec = info.metadata.get("recorder")
    if rec is not None:
        lines.append("recorder:  " + format_losses(rec))
    if info.metadata:
        lines.append("metadata:  " + ", ".join(sorted(info.metadata)))
    return "\n".join(lines)


def format_losses(rec: dict[str, str]) -> str:
    """The `recorder` metadata record in words: drops by topic class, failures, shared."""
    try:
        by_class = json.loads(rec.get("dropped_by_class", "{}"))
    except ValueError:
        by_class = None
    detail = ", ".join(f"{k} {v}" for k, v in by_class.items()) if isinstance(by_class, dict) \
        else ""
    full = f"queue full: {detail}" if detail else "queue full"
    return (f"{rec.get('dropped', '?')} dropped ({full}), {rec.get('failed', '?')} failed, "
            f"{rec.get('underived', '?')} not derived, {rec.get('raw', '?')} raw, "
            f"{rec.get('keyed', '?')} on the keyed channel")


__all__ = ["ChannelView", "LogEntry", "MAX_LISTED_TOPICS", "RunInfo", "RunReader", "TopicInfo",
           "TopicTally", "absolute_glob", "format_info", "format_losses", "glob_regex",
           "globs_overlap", "model_for_topic", "presented_schema", "run_info"]
