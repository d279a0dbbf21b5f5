"""Hostile payloads, floods and junk keys against the recorder core, through real MCAP files.

Whatever arrives is recorded (unparseable payloads raw, byte for byte), the writer never
raises on a payload, channels stay bounded, and the file reads back with the plain mcap
reader as well as with `RunReader` (which presents shared-channel messages under their keys).
"""

from __future__ import annotations

import json
import threading
from pathlib import Path

import pytest
from mcap.reader import make_reader

from antfleet.cli import main
from fleetlog.reader import RunReader, format_info, globs_overlap, run_info
from fleetlog.record import (
    KEYED_ENCODING,
    MAX_PARSE_BYTES,
    MAX_TOPICS,
    RAW_ENCODING,
    LivelinessChange,
    RunWriter,
    parse_payload,
    status_topic,
)
from fleetlog.recorder import (
    RecorderOptions,
    SampleQueue,
    drain,
    progress_line,
    write_loop,
)
from schemas.orders import OrderState, OrderStatus
from schemas.robot import RobotState
from tests.fleetlog.samples import FLEET, KEYS, every_message

T0 = 1_700_000_000_000_000_000
JUNK_KEY = f"{KEYS.prefix}/junk/wéird key/thing"

HOSTILE: dict[str, bytes] = {
    "invalid utf-8": b"\xff\xfe\x00\xc3(",
    "not json": b"hello, not json",
    "empty": b"",
    "1e999": b"[1e999]",
    "stamp 1e999": b'{"stamp": 1e999, "robot_id": "r1"}',
    "NaN": b'{"stamp": NaN}',
    "Infinity": b"[Infinity, -Infinity]",
    "100 kB of {": b"{" * 100_000,
    "100 kB of [": b"[" * 100_000,
    "nested 3000 deep": b"[" * 3000 + b"]" * 3000,
    "objects 3000 deep": b'{"a":' * 3000 + b"1" + b"}" * 3000,
    "utf-16 json": '{"robot_id": "r1"}'.encode("utf-16"),
    "utf-8 bom json": b'\xef\xbb\xbf{"a": 1}',
    "5000-digit int": b"1" * 5000,
    "over MAX_PARSE_BYTES": b"[" + b"0," * (MAX_PARSE_BYTES // 2) + b"0]",
}
"""Payloads that are not strict JSON (or too deep or big to parse): each must be kept raw."""


def hostile_keys() -> list[str]:
    return [KEYS.order_status("x"), KEYS.robot_state("r1"), KEYS.robot_plan("r1"),
            KEYS.fleet_status(), KEYS.map(), JUNK_KEY]


def plain_mcap(path: Path) -> tuple[int, int, list[bytes]]:
    """(channels, messages, data) as the plain mcap library reads the file."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        data = [m.data for _, _, m in reader.iter_messages()]
        summary = reader.get_summary()
    assert summary is not None
    return len(summary.channels), len(data), data


def test_parse_payload_is_strict_and_never_raises() -> None:
    for name, payload in HOSTILE.items():
        assert parse_payload(payload) == (False, None), name
    assert parse_payload(b'{"stamp": 1.5, "x": [1, 2]}') == (True, {"stamp": 1.5, "x": [1, 2]})
    ok, body = parse_payload(b"[" * 200 + b"]" * 200)  # deep but parseable: JSON
    assert ok and isinstance(body, list)


def test_every_hostile_payload_is_kept_raw_on_every_key(tmp_path: Path) -> None:
    """Each hostile payload on each kind of key: recorded byte for byte, nothing raised,
    the file closes and reads back (RunReader and plain mcap)."""
    run = tmp_path / "hostile.mcap"
    sent: list[tuple[str, bytes]] = []
    with open(run, "wb") as fh:
        w = RunWriter(fh, fleet=FLEET)
        i = 0
        for payload in HOSTILE.values():
            for key in hostile_keys():
                w.write_sample(key, payload, T0 + i)
                sent.append((key, payload))
                i += 1
        w.write_sample(KEYS.robot_state("r1"), b"[" * 500 + b"]" * 500, T0 + i)  # deep, valid
        w.close()
    stats = w.stats
    assert stats.raw == len(sent) and stats.failed == 0
    with RunReader(run) as r:
        assert r.indexed
        got = [(e.topic, e.data) for e in r.entries() if e.is_raw]
        deep = [e for e in r.entries("robots/r1/state") if not e.is_raw]
    assert got == sent
    assert len(deep) == 1 and deep[0].encoding == "json"
    channels, n, data = plain_mcap(run)
    assert n == stats.total
    # Status keys share the keyed channel; each other key has one raw channel (+ one json).
    assert channels == len(hostile_keys()) - 1 + 1 + 1
    for payload in HOSTILE.values():
        assert any(d == payload for d in data)  # own raw channels: the bytes as they came
        assert any(d.endswith(b"\n" + payload) for d in data)  # keyed: header line, then them
    print(f"\nsurvived {len(HOSTILE)} hostile kinds x {len(hostile_keys())} keys "
          f"= {len(sent)} payloads, all raw, {channels} channels")


@pytest.mark.parametrize("exc", [RecursionError, MemoryError, ValueError, TypeError,
                                 OverflowError, KeyError, RuntimeError])
def test_anything_the_parser_raises_means_raw(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                              exc: type[Exception]) -> None:
    import fleetlog.record as record

    def boom(*_a: object, **_k: object) -> object:
        raise exc("hostile")

    run = tmp_path / "run.mcap"
    with open(run, "wb") as fh:
        w = RunWriter(fh, fleet=FLEET)
        monkeypatch.setattr(record.json, "loads", boom)
        w.write_sample(KEYS.robot_state("r1"), b'{"robot_id": "r1"}', T0)
        w.write_sample(KEYS.order_status("o1"), b'{"order_id": "o1"}', T0 + 1)
        monkeypatch.undo()
        w.close()
    with RunReader(run) as r:
        es = list(r.entries())
    assert [(e.topic, e.is_raw) for e in es] == [(KEYS.robot_state("r1"), True),
                                                (KEYS.order_status("o1"), True)]
    assert w.stats.raw == 2


def test_a_derivation_that_raises_keeps_the_message(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    from fleetlog.foxglove import FoxgloveDeriver

    def boom(*_a: object, **_k: object) -> list[object]:
        raise MemoryError("hostile")

    monkeypatch.setattr(FoxgloveDeriver, "derive", boom)
    run = tmp_path / "run.mcap"
    with open(run, "wb") as fh:
        w = RunWriter(fh, fleet=FLEET)
        for i, (key, m) in enumerate(every_message()):
            w.write_sample(key, m.to_bytes(), T0 + i)
        w.close()
    assert w.stats.underived >= 3 and w.stats.derived == 0  # state, plan and map
    with RunReader(run) as r:
        assert [(e.topic, m) for e, m in r.messages()] == every_message()
        assert r.metadata()["recorder"]["underived"] == str(w.stats.underived)


def test_payloads_cannot_fool_the_metadata_or_draw_other_robots(tmp_path: Path) -> None:
    """A junk map is not noted as the run's map (the real one after it is); a state naming
    another robot draws nothing; a map whose runs exceed its grid is not drawn."""
    msgs = dict(every_message())
    state = msgs[KEYS.robot_state("r1")]
    assert isinstance(state, RobotState)
    liar = state.model_copy(update={"robot_id": "r2"})
    huge = json.loads(msgs[KEYS.map()].to_bytes())
    huge["occupancy_rle"] = [10**12]
    run = tmp_path / "run.mcap"
    with open(run, "wb") as fh:
        w = RunWriter(fh, fleet=FLEET)
        w.write_sample(KEYS.map(), b'{"name": "junk"}', T0)
        w.write_sample(KEYS.map(), json.dumps(huge).encode(), T0 + 1)
        w.write_sample(KEYS.robot_state("r1"), liar.to_bytes(), T0 + 2)
        w.write_sample(KEYS.map(), msgs[KEYS.map()].to_bytes(), T0 + 3)
        w.close()
    with RunReader(run) as r:
        meta = r.metadata()
        derived = [e.topic for e in r.entries("/foxglove/**")]
    assert meta["map"]["name"] == "tiny"
    assert derived == ["/foxglove/map"]  # from the valid map only; nothing for r2


def test_status_keys_share_one_channel_and_read_back_by_key(tmp_path: Path) -> None:
    """2,000 order ids: one status channel (plus one keyed channel for the junk), every
    message read back under its own key, typed, and `antfleet analyze`'s loader sees them."""
    from fleetlog.analyze import load_run

    run = tmp_path / "status.mcap"
    statuses = [OrderStatus(stamp=1.0 + i * 1e-3, order_id=f"o{i}", state=OrderState.ACCEPTED)
                for i in range(2000)]
    with open(run, "wb") as fh:
        w = RunWriter(fh, fleet=FLEET)
        for i, st in enumerate(statuses):
            w.write_sample(KEYS.order_status(st.order_id), st.to_bytes(), T0 + 2 * i)
            w.write_sample(KEYS.order_status(f"junk{i}"), b"junk \xff", T0 + 2 * i + 1)
        # A status naming another order is kept, keyed, under the key it came on.
        w.write_sample(KEYS.order_status("o1"), statuses[2].to_bytes(), T0 + 10**7)
        w.close()
    with open(run, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    topics = sorted((c.topic, c.message_encoding) for c in summary.channels.values())
    assert topics == [(f"{KEYS.prefix}/**", KEYED_ENCODING), (status_topic(FLEET), "json")]
    with RunReader(run) as r:
        typed = list(r.messages("orders/*/status", model=OrderStatus))
        assert [(e.topic, m) for e, m in typed[:2000]] == [
            (KEYS.order_status(s.order_id), s) for s in statuses]
        assert typed[2000][0].topic == KEYS.order_status("o1") and typed[2000][1] == statuses[2]
        assert all(e.schema == "antfleet.OrderStatus" for e, _ in typed)
        one = list(r.entries(KEYS.order_status("o17")))
        assert [(e.topic, e.data) for e in one] == [(KEYS.order_status("o17"),
                                                     statuses[17].to_bytes())]
        junk = list(r.entries("antfleet/*/orders/junk5/status"))
        assert [(e.data, e.is_raw, e.schema) for e in junk] == [(b"junk \xff", True, None)]
        assert list(r.entries("robots/*/state")) == []
        assert len(r.info().topics) == 4000
    data = load_run(run)
    assert len(data.statuses) == 2000 and data.statuses["o2"] == [statuses[2], statuses[2]]


def test_channels_are_capped_and_overflow_reads_back(tmp_path: Path) -> None:
    """2,000 junk keys beyond MAX_TOPICS: the file has MAX_TOPICS channels plus one keyed
    channel, and every message (data and liveliness) reads back under its key."""
    run = tmp_path / "cap.mcap"
    state = dict(every_message())[KEYS.robot_state("r1")]
    n = MAX_TOPICS + 2000
    with open(run, "wb") as fh:
        w = RunWriter(fh, fleet=FLEET, foxglove=False)
        for i in range(n):
            w.write_sample(f"{KEYS.prefix}/junk/{i}", b'{"i": %d}' % i, T0 + i)
        w.write_sample(KEYS.robot_state("r1"), state.to_bytes(), T0 + n)
        w.write_liveliness(KEYS.robot_alive("r1"), True, T0 + n + 1)
        w.close()
    channels, messages, _ = plain_mcap(run)
    assert channels == MAX_TOPICS + 1 and messages == n + 2
    assert w.stats.keyed == n + 2 - MAX_TOPICS
    with RunReader(run) as r:
        late = list(r.entries(f"antfleet/{FLEET}/junk/{n - 1}"))
        assert [(e.json(), e.encoding, e.schema) for e in late] == [({"i": n - 1}, "json", None)]
        assert [m for _, m in r.messages("robots/*/state", model=RobotState)] == [state]
        assert [m.alive for _, m in r.messages("robots/r1/alive", model=LivelinessChange)] == [
            True]
        info = r.info()
    assert len(info.topics) == n + 2 and info.messages == n + 2
    print(f"\n{n} distinct keys -> {channels} channels ({w.stats.keyed} messages keyed)")


def test_configured_robots_always_get_their_own_channels(tmp_path: Path) -> None:
    from schemas.config import FleetConfig, RobotConfig
    from schemas.robot import Pose2D

    cfg = FleetConfig(fleet=FLEET, robots=[RobotConfig(robot_id="r1", start=Pose2D(x=0, y=0))])
    run = tmp_path / "run.mcap"
    with open(run, "wb") as fh:
        w = RunWriter(fh, fleet=FLEET, config=cfg, max_topics=3)
        for i in range(5):
            w.write_sample(f"{KEYS.prefix}/junk/{i}", b"{}", T0 + i)
        w.write_sample(KEYS.robot_state("r1"), b"{}", T0 + 9)
        w.close()
    with open(run, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    assert KEYS.robot_state("r1") in {c.topic for c in summary.channels.values()}


def test_stats_tally_is_bounded(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import fleetlog.record as record

    monkeypatch.setattr(record, "MAX_TALLIED_KEYS", 10)
    with open(tmp_path / "run.mcap", "wb") as fh:
        w = RunWriter(fh, fleet=FLEET, max_topics=2)
        for i in range(100):
            w.write_sample(KEYS.order_status(f"j{i}"), b"x", T0 + i)
        w.close()
    assert len(w.stats.messages) <= 11 and w.stats.total == 100


def test_long_keys_get_no_channel_of_their_own(tmp_path: Path) -> None:
    run = tmp_path / "run.mcap"
    long_key = f"{KEYS.prefix}/junk/" + "k" * 60_000
    with open(run, "wb") as fh:
        w = RunWriter(fh, fleet=FLEET)
        for i in range(50):
            w.write_sample(long_key + str(i), b"{}", T0 + i)
        w.close()
    assert plain_mcap(run)[0] == 1  # the keyed channel
    assert max(len(t) for t in w.stats.messages) < 100
    with RunReader(run) as r:
        assert [e.topic for e in r.entries(long_key + "7")] == [long_key + "7"]


def test_unfinished_file_presents_shared_channels_too(tmp_path: Path) -> None:
    """A recorder killed after a flush: the footer-less scan presents keys like the index."""
    run = tmp_path / "cut.mcap"
    fh = open(run, "wb")  # noqa: SIM115 - left open: the writer "crashes"
    w = RunWriter(fh, fleet=FLEET, max_topics=1)
    st = OrderStatus(stamp=1.0, order_id="o1", state=OrderState.ACCEPTED)
    w.write_sample(KEYS.order_status("o1"), st.to_bytes(), T0)
    w.write_sample(KEYS.robot_state("r9"), b"\x00raw", T0 + 1)
    w.flush()
    try:
        with RunReader(run) as r:
            assert not r.indexed
            assert [(e.topic, e.data) for e in r.entries()] == [
                (KEYS.order_status("o1"), st.to_bytes()), (KEYS.robot_state("r9"), b"\x00raw")]
            assert [m for _, m in r.messages("orders/o1/status")] == [st]
            cut = [(e.topic, e.data) for e in r.entries()]
    finally:
        fh.close()
    from fleetlog.recover import recover

    recover(run, tmp_path / "fixed.mcap")  # copies the shared channels, metadata and all
    with RunReader(tmp_path / "fixed.mcap") as r:
        assert r.indexed and [(e.topic, e.data) for e in r.entries()] == cut


def test_globs_overlap() -> None:
    status = status_topic(FLEET)
    for g in ["orders/*/status", "orders/o1/status", "antfleet/**", "**", "orders/**",
              f"antfleet/{FLEET}/orders/o*/status", "antfleet/*/*/*/status"]:
        assert globs_overlap(g, status), g
    for g in ["robots/*/state", "orders/submit", "/foxglove/**", "antfleet/other/orders/*/status",
              "orders/*/status/x"]:
        assert not globs_overlap(g, status), g


def test_bounded_queue_drops_and_counts_by_topic_class() -> None:
    q = SampleQueue(max_items=100, max_bytes=10_000)
    for i in range(150):
        q.put((0, KEYS.robot_state("r1") if i % 2 else KEYS.order_status(f"o{i}"), b"x", i))
    assert len(q) == 100 and sum(q.dropped().values()) == 50
    assert q.dropped() == {"robot_state": 25, "order_status": 25}
    q2 = SampleQueue(max_items=100, max_bytes=1000)
    assert q2.put((0, JUNK_KEY, b"a" * 600, 0))
    assert not q2.put((0, JUNK_KEY, b"a" * 600, 1))  # bytes bound, not count
    assert not q2.room_for(JUNK_KEY, 600)
    assert q2.dropped() == {"other": 1}
    assert q2.get(0.0) is not None and q2.get(0.0) is None
    assert q2.put((0, JUNK_KEY, b"a" * 600, 2))  # room again once the writer took it


def test_writer_loop_survives_failures_and_reports_drops(tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch,
                                                         capsys: pytest.CaptureFixture[str]
                                                         ) -> None:
    """Samples the writer raises on are counted and skipped; queue drops reach the file's
    `recorder` metadata, `antfleet log info` and the final line."""
    run = tmp_path / "loop.mcap"
    q = SampleQueue(max_items=50)
    fh = open(run, "wb")  # noqa: SIM115 - closed below
    w = RunWriter(fh, fleet=FLEET)
    real = w.write_sample

    def flaky(key: str, payload: bytes, t: int) -> None:
        if payload == b"boom":
            raise RuntimeError("the writer broke on this one")
        real(key, payload, t)

    monkeypatch.setattr(w, "write_sample", flaky)
    for i in range(80):  # 30 beyond the queue: dropped
        q.put((0, KEYS.robot_state("r1"), b"boom" if i % 10 == 0 else b"[1e999]", T0 + i))
    stop = threading.Event()
    opts = RecorderOptions(out=str(run), flush_period_s=0.01, progress_period_s=0.01)
    lines: list[str] = []
    loop = threading.Thread(target=write_loop, args=(q, w, stop, opts, lines.append))
    loop.start()
    idle = threading.Event()  # never set: a sleep that reads as one

    def drained() -> None:
        while len(q) and not idle.wait(0.01):
            pass

    # Tokens only once the loop has drained the full queue: put earlier, on a loaded
    # machine, they met a queue still full and were dropped too.
    drained()
    for i in range(10):
        q.put((1, KEYS.robot_alive(f"r{i}"), b"", T0 + 100 + i))
    drained()
    stop.set()
    loop.join(10)
    assert not loop.is_alive()
    drain(q, w)
    w.stats.dropped = q.dropped()
    w.close()
    fh.close()
    assert w.stats.failed == 5 and w.stats.dropped == {"robot_state": 30}
    assert w.stats.raw == 45 and w.stats.bus == 55
    final = progress_line(w.stats, run.stat().st_size, final=True)
    assert "30 dropped (queue full: robot_state 30), 5 failed" in final
    meta = run_info(run).metadata["recorder"]
    assert (meta["dropped"], meta["failed"]) == ("30", "5")
    assert json.loads(meta["dropped_by_class"]) == {"robot_state": 30}
    assert "30 dropped (queue full: robot_state 30), 5 failed" in format_info(run_info(run))
    capsys.readouterr()
    assert main(["log", "info", str(run)]) == 0
    assert "recorder:  30 dropped" in capsys.readouterr().out
    assert plain_mcap(run)[1] == w.stats.total
    print(f"\n{final}")


def test_shared_raw_payloads_keep_their_bytes() -> None:
    """The keyed framing round-trips any key and any bytes (newlines included)."""
    from fleetlog.record import frame_keyed, unframe_keyed

    for key in [JUNK_KEY, 'antfleet/f/we"ird\n/key', "antfleet/f/ü"]:
        for payload in [b"", b"\n\n", b"\xff" * 10, b'{"a": 1}\n']:
            assert unframe_keyed(frame_keyed(key, RAW_ENCODING, payload)) == (
                key, RAW_ENCODING, payload)
    with pytest.raises(ValueError):
        unframe_keyed(b"no header")
