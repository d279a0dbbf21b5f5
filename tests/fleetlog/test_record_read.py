"""Record/read round trips through real MCAP files (BytesIO and disk)."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest
from mcap.reader import make_reader

from fleetlog.errors import LogFormatError
from fleetlog.reader import RunReader, glob_regex
from fleetlog.record import RAW_ENCODING, LivelinessChange, RunWriter
from schemas.common import Message
from schemas.registry import MODEL_BY_KIND
from tests.fleetlog.samples import FLEET, KEYS, every_message

T0 = 1_700_000_000_000_000_000


def write_run(path: Path, messages, flush_every: int = 0, close: bool = True) -> RunWriter:
    fh = open(path, "wb")
    w = RunWriter(fh, fleet=FLEET)
    for i, (key, msg) in enumerate(messages):
        w.write_sample(key, msg.to_bytes(), T0 + i * 1_000_000)
        if flush_every and (i + 1) % flush_every == 0:
            w.flush()
    if close:
        w.close()
        fh.close()
    else:
        fh.flush()
    return w


def test_every_message_type_round_trips(tmp_path: Path) -> None:
    """Each registered model written on its key reads back equal, typed, with its times."""
    msgs = every_message()
    assert {type(m) for _, m in msgs} == set(MODEL_BY_KIND.values())
    run = tmp_path / "run.mcap"
    write_run(run, msgs)
    with RunReader(run) as r:
        assert r.indexed
        got = list(r.messages(["antfleet/**"]))
    assert [(e.topic, m) for e, m in got] == msgs
    for i, (e, m) in enumerate(got):
        assert isinstance(m, Message)
        assert e.log_time == T0 + i * 1_000_000
        assert e.publish_time == round(m.stamp * 1e9)  # fleet time, from the stamp
        assert e.schema == f"antfleet.{type(m).__name__}"


def test_schemas_are_the_models_json_schemas(tmp_path: Path) -> None:
    """Channels carry `json` messages with the model's JSON Schema (what Foxglove reads)."""
    run = tmp_path / "run.mcap"
    write_run(run, every_message())
    with open(run, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        for ch in summary.channels.values():
            if ch.topic.startswith("/foxglove"):
                continue
            schema = summary.schemas[ch.schema_id]
            assert ch.message_encoding == "json"
            assert schema.encoding == "jsonschema"
            model = MODEL_BY_KIND[next(k for k, m in MODEL_BY_KIND.items()
                                       if m.__name__ == ch.metadata["model"])]
            assert json.loads(schema.data) == model.model_json_schema()


def test_topic_glob_and_time_range(tmp_path: Path) -> None:
    """Relative globs select by key; the log-time range is start-inclusive, end-exclusive."""
    run = tmp_path / "run.mcap"
    write_run(run, every_message())
    with RunReader(run) as r:
        robots = [e.topic for e in r.entries("robots/*/*")]
        assert robots == [KEYS.robot_plan("r1"), KEYS.robot_state("r1"), KEYS.robot_events("r1"),
                          KEYS.robot_pause("r1")]
        window = [e.topic for e in r.entries("antfleet/**", start_ns=T0 + 3_000_000,
                                              end_ns=T0 + 5_000_000)]
        assert window == [KEYS.robot_plan("r1"), KEYS.robot_state("r1")]
        from schemas.robot import RobotState

        states = list(r.messages(model=RobotState))
        assert len(states) == 1 and states[0][1].robot_id == "r1"
        # Fleet-time bounds act on the stamps (1.0 .. 3.5 in the samples).
        stamps = [e.fleet_time for e, _ in r.messages("antfleet/**", fleet_start=1.5,
                                                        fleet_end=3.0)]
        assert stamps == [1.5, 2.0, 2.5]
    assert glob_regex("**").match("/foxglove/map")


def test_unknown_keys_and_raw_payloads_are_recorded(tmp_path: Path) -> None:
    """A key outside the contract is recorded schema-less; a non-JSON payload byte for byte."""
    run = tmp_path / "run.mcap"
    with open(run, "wb") as fh:
        w = RunWriter(fh, fleet=FLEET)
        w.write_sample(f"{KEYS.prefix}/custom/thing", b'{"hello": 1}', T0)
        w.write_sample(KEYS.robot_state("r1"), b"\xff\x00 not json", T0 + 1)
        w.write_sample(KEYS.robot_state("r1"), b'{"robot_id": "r1"}', T0 + 2)  # JSON, invalid
        w.close()
    with RunReader(run) as r:
        es = list(r.entries())
        assert [(e.topic, e.schema, e.encoding) for e in es] == [
            (f"{KEYS.prefix}/custom/thing", None, "json"),
            (KEYS.robot_state("r1"), None, RAW_ENCODING),
            (KEYS.robot_state("r1"), "antfleet.RobotState", "json"),
        ]
        assert es[0].json() == {"hello": 1} and es[0].model() is None
        assert es[1].data == b"\xff\x00 not json" and es[1].publish_time == T0 + 1
        assert list(r.messages()) == []  # nothing valid to type
        with pytest.raises(LogFormatError, match="robots/r1/state at log_time"):
            list(r.messages(on_invalid="raise"))


def test_liveliness_changes_have_their_own_schema(tmp_path: Path) -> None:
    """Token appear/vanish become LivelinessChange messages on the token's key (via BytesIO)."""
    buf = io.BytesIO()
    w = RunWriter(buf, fleet=FLEET)
    w.write_liveliness(KEYS.robot_alive("r1"), True, T0)
    w.write_liveliness(KEYS.robot_alive("r1"), False, T0 + 5)
    w.close()
    run = tmp_path / "live.mcap"
    run.write_bytes(buf.getvalue())
    with RunReader(run) as r:
        got = [m for _, m in r.messages("robots/*/alive")]
    assert got == [LivelinessChange(alive=True), LivelinessChange(alive=False)]


def test_recorded_count_is_the_files_message_count(tmp_path: Path) -> None:
    """What the recorder prints equals `log info` and the summary statistics: derived
    Foxglove messages, liveliness changes and raw payloads are all in the file."""
    from fleetlog.reader import run_info
    from fleetlog.recorder import _progress_line

    run = tmp_path / "run.mcap"
    with open(run, "wb") as fh:
        w = RunWriter(fh, fleet=FLEET)
        for i, (key, msg) in enumerate(every_message() * 3):
            w.write_sample(key, msg.to_bytes(), T0 + i)
        w.write_sample(KEYS.robot_state("r1"), b"\xff not json", T0 + 100)
        w.write_liveliness(KEYS.robot_alive("r1"), True, T0 + 101)
        w.close()
    stats = w.stats
    info = run_info(run)
    with open(run, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    assert stats.derived > 0 and stats.raw == 1
    assert stats.total == info.messages == summary.statistics.message_count
    assert stats.bus == 3 * len(every_message()) + 2
    assert len(stats.messages) == len(info.topics)
    assert {t: i.count for t, i in info.topics.items()} == dict(stats.messages)
    assert _progress_line(stats, run.stat().st_size, final=True).startswith(
        f"recorded {info.messages} messages on {len(info.topics)} topics ")


def test_metadata_holds_version_and_clock(tmp_path: Path) -> None:
    """The antfleet metadata record names the version; the clock is learnt from fleet/status."""
    run = tmp_path / "run.mcap"
    write_run(run, every_message())
    with RunReader(run) as r:
        meta = r.metadata()
    assert meta["antfleet"]["fleet"] == FLEET and meta["antfleet"]["version"]
    assert (meta["map"]["name"], meta["map"]["width"]) == ("tiny", "4")
    assert float(meta["fleet_clock"]["speed"]) == 10.0


def test_not_mcap_is_a_named_error(tmp_path: Path) -> None:
    """A file that is not MCAP fails with an error naming it."""
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"hello world, not an mcap file")
    with pytest.raises(LogFormatError, match="bad.mcap: not an MCAP file"):
        RunReader(bad)


def test_file_order_and_log_time_order_reads_agree(tmp_path: Path) -> None:
    """The fast file-order path yields the same entries as mcap's ordered reader."""
    run = tmp_path / "run.mcap"
    msgs = every_message() * 30
    write_run(run, msgs, flush_every=7)
    with RunReader(run) as r:
        fast = list(r.entries(log_time_order=False))
        ordered = list(r.entries())
        assert fast == ordered  # written in log-time order, so even the order matches
        lo, hi = T0 + 50_000_000, T0 + 90_000_000
        assert list(r.entries("robots/**", lo, hi, log_time_order=False)) == list(
            r.entries("robots/**", lo, hi))


def test_chunk_parser_matches_mcap(tmp_path: Path) -> None:
    """scan.chunk_records parses every chunk exactly as mcap's breakup_chunk does."""
    import struct

    from mcap.data_stream import ReadDataStream
    from mcap.records import Chunk
    from mcap.stream_reader import breakup_chunk

    from fleetlog.scan import chunk_records

    run = tmp_path / "run.mcap"
    write_run(run, every_message() * 10, flush_every=5)
    data = run.read_bytes()
    pos, chunks = 8, 0
    while pos < len(data) - 8:
        op, length = struct.unpack_from("<BQ", data, pos)
        body = data[pos + 9: pos + 9 + length]
        if op == 0x06:
            ref = breakup_chunk(Chunk.read(ReadDataStream(io.BytesIO(body))), validate_crc=True)
            assert chunk_records(body) == ref
            chunks += 1
        pos += 9 + length
    assert chunks >= 16
