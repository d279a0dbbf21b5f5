"""`antfleet live` without a fleet: its pure parts, and the real foxglove-sdk server fed by the
recorder's derivation, junk included, read back by a real WebSocket client."""

from __future__ import annotations

import json
import time

import pytest
from websockets.sync.client import connect
from websockets.typing import Subprotocol

from antfleet.live import LiveError, parse_listen
from antfleet.live.options import MAX_MESSAGE_BYTES
from antfleet.live.sink import FoxgloveSink, Latch
from antfleet.tap import Once, superseded_states
from fleetlog.channels import KEYED_ENCODING, RAW_ENCODING, FleetChannels, Out
from tests.fleetlog.samples import FLEET, KEYS, every_message

T0 = 1_700_000_000_000_000_000


def test_parse_listen_names_a_bad_value() -> None:
    """HOST:PORT, IPv6 in brackets; anything else is one LiveError naming it."""
    assert parse_listen("127.0.0.1:8765") == ("127.0.0.1", 8765)
    assert parse_listen("[::1]:0") == ("::1", 0)
    for bad in ("8765", "host:", ":1", "h:99999", "h:x"):
        with pytest.raises(LiveError, match="--listen"):
            parse_listen(bad)


def test_only_the_newest_state_of_a_robot_in_a_batch_is_kept() -> None:
    """Older states of the same key are skipped; other kinds never are."""
    s1, s2, plan = KEYS.robot_state("r1"), KEYS.robot_state("r2"), KEYS.robot_plan("r1")
    items = [(0, s1, b"a", 0), (0, s2, b"b", 0), (0, plan, b"p", 0), (0, s1, b"c", 0),
             (0, plan, b"q", 0), (1, s1, b"", 0)]
    assert superseded_states(items) == {0}


def test_a_plan_both_subscribers_deliver_is_sent_once_and_memory_is_bounded() -> None:
    once = Once(max_keys=2)
    assert not once.again("a", b"1") and once.again("a", b"1") and not once.again("a", b"2")
    assert not once.again("b", b"1") and not once.again("c", b"1")  # forgot a and b
    assert not once.again("a", b"2")


def test_the_latch_keeps_what_a_late_client_needs() -> None:
    """The newest map and plan per topic, each robot's entity; no states or statuses."""
    ch = FleetChannels(FLEET)
    latch = Latch(KEYS.map())
    for i, (key, m) in enumerate(every_message() * 2):
        for out in ch.sample(key, m.to_bytes(), T0 + i):
            if isinstance(out, Out):
                latch.keep(out)
    kept = sorted(o.topic for o in latch.replay())
    assert kept == ["/foxglove/map", "/foxglove/plans/r1", "/foxglove/robots", KEYS.map()]
    assert all(o.log_time_ns >= T0 + 8 for o in latch.replay() if o.topic != "/foxglove/robots")
    assert latch.latched("/foxglove/plans/r9") and not latch.latched("/foxglove/tf")


def test_the_server_advertises_what_the_recorder_would_write() -> None:
    """Every channel the derivation makes (typed, schema-less, raw, keyed, derived) is
    advertised with its encoding, schema name and schema, and its bytes arrive; a message
    over the size cap is not sent, but its channel is advertised."""
    subscribed: list[str] = []
    sink = FoxgloveSink("127.0.0.1", 0, "test", subscribed.append)
    try:
        ch = FleetChannels(FLEET, max_topics=12)
        outs: list[Out] = []
        samples = [(k, m.to_bytes()) for k, m in every_message()] + [
            (KEYS.robot_state("r3"), b"\xff junk"), (f"antfleet/{FLEET}/new/key", b"{}"),
            (KEYS.order_status("o2"), b'{"order_id": "o3"}'),
            (KEYS.robot_events("r4"), b"\xfe" * (MAX_MESSAGE_BYTES + 1))]
        for i, (key, payload) in enumerate(samples):
            outs += [o for o in ch.sample(key, payload, T0 + i) if isinstance(o, Out)]
        outs += [o for o in ch.liveliness(KEYS.robot_alive("r1"), True, T0) if isinstance(o, Out)]
        sent = [sink.log(o, o.log_time_ns) for o in outs]
        assert sent.count(False) == 1 and not sent[-2]  # the oversized one: advertised only
        want = {o.topic: (o.encoding, o.schema or "",
                          o.schema_data().decode() if o.schema_data else "") for o in outs}
        assert {RAW_ENCODING, KEYED_ENCODING} <= {e for e, _, _ in want.values()}
        with connect(f"ws://127.0.0.1:{sink.server.port}", open_timeout=10,
                     subprotocols=[Subprotocol("foxglove.sdk.v1")]) as ws:
            channels: dict[int, dict[str, str]] = {}
            deadline = time.monotonic() + 10
            while len(channels) < len(want) and time.monotonic() < deadline:
                msg = json.loads(ws.recv(timeout=10))
                if msg["op"] == "advertise":
                    channels.update({c["id"]: c for c in msg["channels"]})
            got = {c["topic"]: (c["encoding"], c["schemaName"], c["schema"])
                   for c in channels.values()}
            assert got == want
            raw = next(cid for cid, c in channels.items()
                       if c["topic"] == KEYS.robot_state("r3"))
            ws.send(json.dumps({"op": "subscribe",
                                "subscriptions": [{"id": 7, "channelId": raw}]}))
            deadline = time.monotonic() + 10
            while not subscribed and time.monotonic() < deadline:
                time.sleep(0.01)
            sink.log(next(o for o in outs if o.topic == KEYS.robot_state("r3")), T0)
            frame = ws.recv(timeout=10)
            assert isinstance(frame, bytes) and frame[0] == 1 and frame[13:] == b"\xff junk"
        assert subscribed == [KEYS.robot_state("r3")]
    finally:
        sink.stop()
