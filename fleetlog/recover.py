"""Rewrite a run cut short (SIGKILL, power loss) as a complete, indexed MCAP file."""

from __future__ import annotations

import os
from dataclasses import dataclass

from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.writer import CompressionType, Writer

from fleetlog.errors import LogFormatError
from fleetlog.record import CHUNK_SIZE, LIBRARY, PROFILE
from fleetlog.scan import ScanReport, open_run, scan_records


@dataclass(frozen=True)
class RecoveryReport:
    """What `recover` kept; `orphans` are messages whose channel record was lost."""

    messages: int
    channels: int
    schemas: int
    metadata: int
    attachments: int
    orphans: int
    chunks: int
    bad_chunks: int
    input_bytes: int
    used_bytes: int
    was_complete: bool
    reason: str


def recover(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> RecoveryReport:
    """Copy every record before the cut in `src` into a new complete file `dst`."""
    if os.path.abspath(src) == os.path.abspath(dst):
        raise LogFormatError(f"{os.fspath(dst)}: recover needs an output other than its input")
    scan = ScanReport()
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    n_msg = n_meta = n_att = orphans = 0
    with open_run(src) as fin, open(dst, "wb") as fout:
        writer = Writer(fout, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        writer.start(profile=PROFILE, library=LIBRARY)
        for rec in scan_records(fin, scan, os.fspath(src)):
            if isinstance(rec, Message):
                cid = channel_ids.get(rec.channel_id)
                if cid is None:
                    orphans += 1
                    continue
                writer.add_message(cid, rec.log_time, rec.data, rec.publish_time, rec.sequence)
                n_msg += 1
            elif isinstance(rec, Schema):
                if rec.id not in schema_ids:
                    schema_ids[rec.id] = writer.register_schema(rec.name, rec.encoding, rec.data)
            elif isinstance(rec, Channel):
                if rec.id not in channel_ids:
                    sid = schema_ids.get(rec.schema_id, 0) if rec.schema_id else 0
                    channel_ids[rec.id] = writer.register_channel(
                        rec.topic, rec.message_encoding, sid, dict(rec.metadata))
            elif isinstance(rec, Metadata):
                writer.add_metadata(rec.name, dict(rec.metadata))
                n_meta += 1
            elif isinstance(rec, Attachment):
                writer.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type,
                                      rec.data)
                n_att += 1
        writer.finish()
    return RecoveryReport(
        messages=n_msg, channels=len(channel_ids), schemas=len(schema_ids), metadata=n_meta,
        attachments=n_att, orphans=orphans, chunks=scan.chunks, bad_chunks=scan.bad_chunks,
        input_bytes=scan.size, used_bytes=scan.stopped_at, was_complete=scan.complete,
        reason=scan.reason or "complete file",
    )


__all__ = ["RecoveryReport", "recover"]
