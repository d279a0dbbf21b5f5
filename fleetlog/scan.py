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
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from typing import IO, cast

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, McapRecord, Message, Metadata, Schema

from fleetlog.errors import LogFormatError

MAGIC = bytes([137, 77, 67, 65, 80, 48, 13, 10])
_HEADER = struct.Struct("<BQ")
_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, compression len
_MSG_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_U64 = struct.Struct("<Q")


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


MessageTuple = tuple[int, int, int, int, bytes]  # channel id, sequence, log, publish, data


def chunk_records(body: bytes, validate_crc: bool = True) -> list[McapRecord]:
    """The Schema, Channel and Message records inside one chunk record's body.

    Same result as mcap's `breakup_chunk(Chunk.read(...))`; raises ValueError for a
    damaged chunk.
    """
    return [Message(channel_id=r[0], sequence=r[1], log_time=r[2], publish_time=r[3],
                    data=r[4]) if isinstance(r, tuple) else r
            for r in chunk_items(body, validate_crc)]


def chunk_items(body: bytes, validate_crc: bool = True) -> list[McapRecord | MessageTuple]:
    """Like `chunk_records` but messages as plain tuples (cid, seq, log, publish, data).

    Parsed with `struct` straight from the decompressed buffer: mcap's field-by-field
    stream reads and record objects were most of the read time of a 100k-message run.
    """
    try:
        _, _, usize, crc, clen = _CHUNK_HEAD.unpack_from(body, 0)
        off = _CHUNK_HEAD.size
        compression = body[off:off + clen].decode()
        off += clen
        (dlen,) = _U64.unpack_from(body, off)
        raw = body[off + 8: off + 8 + dlen]
        if compression == "zstd":
            buf = zstandard.ZstdDecompressor().decompress(raw, max_output_size=usize)
        elif compression == "lz4":
            import lz4.frame

            buf = lz4.frame.decompress(raw)
        elif compression == "":
            buf = raw
        else:
            raise ValueError(f"unsupported chunk compression {compression!r}")
    except (struct.error, UnicodeDecodeError, zstandard.ZstdError, RuntimeError) as exc:
        raise ValueError(f"damaged chunk: {exc}") from None
    if validate_crc and crc and zlib.crc32(buf) != crc:
        raise ValueError("chunk CRC mismatch")
    out: list[McapRecord | MessageTuple] = []
    pos, end = 0, len(buf)
    unpack_msg, unpack_len = _MSG_HEAD.unpack_from, _U64.unpack_from
    try:
        while pos < end:
            opcode = buf[pos]
            (length,) = unpack_len(buf, pos + 1)
            start = pos + 9
            pos = start + length
            if opcode == Opcode.MESSAGE:
                # struct's unpack is typed tuple[Any, ...]; the header is four ints
                out.append(cast(MessageTuple, (*unpack_msg(buf, start), buf[start + 22:pos])))
            elif opcode == Opcode.CHANNEL:
                out.append(Channel.read(ReadDataStream(io.BytesIO(buf[start:pos]))))
            elif opcode == Opcode.SCHEMA:
                out.append(Schema.read(ReadDataStream(io.BytesIO(buf[start:pos]))))
    except (struct.error, IndexError, McapError) as exc:
        raise ValueError(f"damaged chunk: {exc}") from None
    return out


def _records(opcode: int, body: bytes, length: int, rep: ScanReport) -> Iterator[McapRecord]:
    data = ReadDataStream(io.BytesIO(body))
    if opcode == Opcode.CHUNK:
        rep.chunks += 1
        try:
            records = chunk_records(body)
        except ValueError:
            rep.bad_chunks += 1  # a damaged chunk is skipped whole; the next one may be fine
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


__all__ = ["MAGIC", "MessageTuple", "ScanReport", "chunk_items", "chunk_records", "file_size",
           "has_footer", "open_run", "scan_records"]
