"""The typed reader: a run's messages as pydantic models, by topic glob and time range.

A finished file is read through its summary and chunk index (only chunks that
hold a wanted topic in the time range are decompressed); a file without a
footer (the recorder was killed) is read by a linear scan up to the cut.
Nothing holds more than one chunk in memory.

Topic globs follow Zenoh's key-expression wildcards: `*` is one chunk, `**` any
number of chunks. A glob that starts with neither `antfleet/` nor `/` nor `**` is
relative to the fleet prefix, so `robots/*/state` means `antfleet/*/robots/*/state`.

Times: `start_ns`/`end_ns` bound `log_time` (receive time, Unix ns, start
inclusive, end exclusive). `LogEntry.fleet_time` is the message stamp in fleet
seconds (the run's `publish_time`).
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Iterable, Iterator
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
from fleetlog.record import RAW_ENCODING, LivelinessChange
from fleetlog.scan import ScanReport, chunk_items, has_footer, open_run, scan_records
from schemas.keys import parse_key
from schemas.registry import model_for_key

M = TypeVar("M", bound=BaseModel)
OnInvalid = Literal["skip", "raise"]


def glob_regex(pattern: str) -> re.Pattern[str]:
    """Compile a Zenoh-style topic glob (`*` one chunk, `**` any chunks) to a regex."""
    if not pattern.startswith(("antfleet/", "/", "**")):
        pattern = "antfleet/*/" + pattern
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


def model_for_topic(topic: str) -> type[BaseModel] | None:
    """The model a topic of a run holds (bus models, or LivelinessChange for tokens)."""
    parsed = parse_key(topic)
    if parsed is not None and parsed.kind.endswith("_alive"):
        return LivelinessChange
    return model_for_key(topic)


@lru_cache(maxsize=4096)
def _cached_model(topic: str) -> type[BaseModel] | None:
    return model_for_topic(topic)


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
        regexes = [glob_regex(t) for t in topics] if topics is not None else None

        def wanted(topic: str) -> bool:
            return regexes is None or any(r.match(topic) for r in regexes)

        if self._summary is not None:
            summary = self._summary
            chosen = {c.id for c in summary.channels.values() if wanted(c.topic)}
            if not chosen:
                return
            if log_time_order:
                with open_run(self.path) as f:
                    topics_list = sorted({summary.channels[c].topic for c in chosen})
                    for schema, channel, msg in self._seeking(f).iter_messages(
                            topics=topics_list if regexes is not None else None,
                            starting_at=start_ns, ending_before=end_ns):
                        yield LogEntry(channel.topic, msg.log_time, msg.publish_time,
                                       msg.data, channel.message_encoding,
                                       schema.name if schema else None)
            else:
                yield from self._indexed_file_order(summary, chosen, start_ns, end_ns)
            return
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        keep: dict[int, bool] = {}
        for rec in self._scan():
            if isinstance(rec, Message):
                ok = keep.get(rec.channel_id)
                if not ok:
                    continue
                if start_ns is not None and rec.log_time < start_ns:
                    continue
                if end_ns is not None and rec.log_time >= end_ns:
                    continue
                ch = channels[rec.channel_id]
                sc = schemas.get(ch.schema_id)
                yield LogEntry(ch.topic, rec.log_time, rec.publish_time, rec.data,
                               ch.message_encoding, sc.name if sc else None)
            elif isinstance(rec, Channel):
                channels[rec.id] = rec
                keep[rec.id] = wanted(rec.topic)
            elif isinstance(rec, Schema):
                schemas[rec.id] = rec

    def _indexed_file_order(self, summary: Summary, chosen: set[int], start_ns: int | None,
                            end_ns: int | None) -> Iterator[LogEntry]:
        """Chunks in file order through the chunk index, parsed by `chunk_items`; chunks
        whose message index shows none of the wanted channels are not even read."""
        meta = {}
        for cid in chosen:
            ch = summary.channels[cid]
            sc = summary.schemas.get(ch.schema_id)
            meta[cid] = (ch.topic, ch.message_encoding, sc.name if sc else None)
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
                    if isinstance(it, tuple):
                        m = meta.get(it[0])
                        if m is not None and lo <= it[2] < hi:
                            yield LogEntry(m[0], it[2], it[3], it[4], m[1], m[2])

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
    width = max((len(t) for t in info.topics), default=5)
    lines.append(f"topics:    {len(info.topics)}")
    for t in info.topics.values() if topics else ():
        lines.append(f"  {t.topic:<{width}}  {t.count:>8} msgs  {t.rate_hz:8.2f} Hz  "
                     f"{t.schema or '(no schema)'}")
    if info.metadata:
        lines.append("metadata:  " + ", ".join(sorted(info.metadata)))
    return "\n".join(lines)


__all__ = ["LogEntry", "RunInfo", "RunReader", "TopicInfo", "TopicTally", "format_info",
           "glob_regex", "model_for_topic", "run_info"]
