"""A linear MCAP scan that tolerates a missing footer and a file cut anywhere.

mcap's own readers need the summary (seeking) or raise at the first short read
(streaming). A recorder killed with SIGKILL leaves a file without summary and
footer, usually ending inside a chunk; this scan yields every record of every
complete top-level record before the cut and reports where and why it stopped.
"""

from __future__ import annotations

import io
import os
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from typing import IO

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, McapRecord, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk

from fleetlog.errors import LogFormatError

MAGIC = bytes([137, 77, 67, 65, 80, 48, 13, 10])
_HEADER = struct.Struct("<BQ")


@dataclass
class ScanReport:
    """How a scan ended: `complete` (footer reached) or `truncated` at `stopped_at` bytes."""

    size: int = 0
    stopped_at: int = 0
    complete: bool = False
    truncated: bool = False
    chunks: int = 0
    bad_chunks: int = 0
    reason: str = ""


def file_size(stream: IO[bytes]) -> int:
    pos = stream.tell()
    end = stream.seek(0, io.SEEK_END)
    stream.seek(pos)
    return end


def has_footer(stream: IO[bytes]) -> bool:
    """True if the file ends with the MCAP magic (a finished file; a cut one almost never does)."""
    size = file_size(stream)
    if size < 2 * len(MAGIC):
        return False
    pos = stream.tell()
    stream.seek(size - len(MAGIC))
    tail = stream.read(len(MAGIC))
    stream.seek(pos)
    return tail == MAGIC


def scan_records(stream: IO[bytes], report: ScanReport | None = None,
                 name: str = "<stream>") -> Iterator[McapRecord]:
    """Yield Schema, Channel, Message, Metadata and Attachment records in file order.

    Records inside chunks are yielded chunk by chunk; a chunk that fails its CRC or
    decompression is skipped and counted in `report.bad_chunks`. The scan stops at the
    footer, at end of file, or at a record that runs past the end (the cut).
    """
    rep = report if report is not None else ScanReport()
    stream.seek(0)
    rep.size = file_size(stream)
    if stream.read(len(MAGIC)) != MAGIC:
        raise LogFormatError(f"{name}: not an MCAP file (bad magic)")
    pos = len(MAGIC)
    while True:
        rep.stopped_at = pos
        head = stream.read(_HEADER.size)
        if len(head) == 0:
            rep.truncated, rep.reason = True, "end of file without footer"
            return
        if len(head) < _HEADER.size:
            rep.truncated, rep.reason = True, f"record header cut at byte {pos}"
            return
        opcode, length = _HEADER.unpack(head)
        if length > rep.size - pos - _HEADER.size:
            rep.truncated = True
            rep.reason = f"record (opcode {opcode:#04x}) at byte {pos} runs past the end"
            return
        body = stream.read(length)
        pos += _HEADER.size + length
        if opcode == Opcode.FOOTER:
            rep.stopped_at, rep.complete = pos, True
            return
        yield from _records(opcode, body, length, rep)


def _records(opcode: int, body: bytes, length: int, rep: ScanReport) -> Iterator[McapRecord]:
    data = ReadDataStream(io.BytesIO(body))
    if opcode == Opcode.CHUNK:
        rep.chunks += 1
        try:
            records = breakup_chunk(Chunk.read(data), validate_crc=True)
        except (McapError, ValueError, struct.error, zstandard.ZstdError):
            # ValueError covers mcap's CRCValidationError: a damaged chunk is skipped whole.
            rep.bad_chunks += 1
            return
        yield from records
    elif opcode == Opcode.SCHEMA:
        yield Schema.read(data)
    elif opcode == Opcode.CHANNEL:
        yield Channel.read(data)
    elif opcode == Opcode.MESSAGE:
        yield Message.read(data, length)
    elif opcode == Opcode.METADATA:
        yield Metadata.read(data)
    elif opcode == Opcode.ATTACHMENT:
        yield Attachment.read(data)
    # Header, indexes, statistics, data end and summary offsets are rebuilt, not copied.


def open_run(path: str | os.PathLike[str]) -> IO[bytes]:
    """Open a run file for reading, naming it in the error if it cannot be opened."""
    try:
        return open(path, "rb")  # noqa: SIM115 - the caller owns the handle
    except FileNotFoundError:
        raise LogFormatError(f"{os.fspath(path)}: no such file") from None


__all__ = ["MAGIC", "ScanReport", "file_size", "has_footer", "open_run", "scan_records"]
