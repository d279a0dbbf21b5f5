"""A real `antfleet record` beside a real router survives hostile traffic and says so.

Every hostile payload on several fleet keys, then 2,000 junk order-status keys, from a
plain Zenoh session; SIGINT then finalises the file: exit 0, the plain mcap reader opens
it, every payload is in it byte for byte, and its channels stay few.
"""

from __future__ import annotations

import signal
from collections import Counter
from pathlib import Path

import pytest
import zenoh
from mcap.reader import make_reader

from antfleet.cli import main
from fleetbus import open_session
from fleetlog.errors import LogFormatError
from fleetlog.reader import RunReader
from schemas.orders import OrderState, OrderStatus
from schemas.transport import SessionSettings
from tests.fleetlog.samples import FLEET, KEYS
from tests.fleetlog.test_record_hostile import HOSTILE, hostile_keys
from tests.procs import spawn, stop, wait_for

pytestmark = pytest.mark.e2e
JUNK_STATUSES = 2000
BLOCK = zenoh.CongestionControl.BLOCK


def bus_on_disk(out: Path) -> Counter[tuple[str, bytes]]:
    """(key, payload) pairs the recorder's file holds so far, as RunReader presents them."""
    try:
        with RunReader(out) as r:
            return Counter((e.topic, e.data) for e in r.entries("antfleet/**")
                           if not e.topic.endswith("/alive"))
    except LogFormatError:
        return Counter()


def test_recorder_survives_hostile_payloads_and_junk_keys(router: str, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]
                                                          ) -> None:
    out, log = tmp_path / "run.mcap", tmp_path / "recorder.log"
    proc = spawn(["record", "--out", str(out), "--connect", router, "--fleet", FLEET,
                  "--flush", "0.2"], log)
    # Big payloads stay over the wire; the one past the parse bound is a unit test's.
    payloads = {k: v for k, v in HOSTILE.items() if len(v) < 1_000_000}
    sent: Counter[tuple[str, bytes]] = Counter()
    try:
        wait_for(lambda: "recording antfleet/" in log.read_text(errors="replace"), 15,
                 "the recorder to subscribe")
        with open_session(SessionSettings(connect=(router,))) as s:
            probe = s.declare_publisher(KEYS.robot_state("r1"), congestion_control=BLOCK)
            wait_for(lambda: probe.matching_status.matching, 10,  # type: ignore[attr-defined]
                     "the recorder's subscription to reach us")
            for payload in payloads.values():
                for key in hostile_keys():
                    s.put(key, payload, congestion_control=BLOCK)
                    sent[(key, payload)] += 1
            for i in range(JUNK_STATUSES):
                key = KEYS.order_status(f"junk{i}")
                payload = (OrderStatus(stamp=1.0, order_id=f"junk{i}", state=OrderState.ACCEPTED)
                           .to_bytes() if i % 2 else b"\xffjunk %d" % i)
                s.put(key, payload, congestion_control=BLOCK)
                sent[(key, payload)] += 1
            wait_for(lambda: bus_on_disk(out) == sent, 60,
                     "the recorder's file to hold every publication")
            probe.undeclare()
    finally:
        rc = stop(proc, signal.SIGINT)
    text = log.read_text(errors="replace")
    assert rc == 0, text
    assert "Traceback" not in text
    final = [ln for ln in text.splitlines() if ln.startswith("recorded ")]
    assert len(final) == 1 and "0 dropped" in final[0] and "0 failed" in final[0], text

    with open(out, "rb") as f:  # the plain mcap reader, no fleetlog
        reader = make_reader(f)
        plain = [(c.topic, c.message_encoding, m.data) for _, c, m in reader.iter_messages()]
        summary = reader.get_summary()
    assert summary is not None
    channels = len(summary.channels)
    assert channels <= len(hostile_keys()) * 2 + 4  # not one per junk key
    for payload in payloads.values():
        assert any(d == payload or d.endswith(b"\n" + payload) for _, _, d in plain)
    with RunReader(out) as r:
        assert r.indexed
        recorded = Counter((e.topic, e.data) for e in r.entries("antfleet/**")
                           if not e.topic.endswith("/alive"))
        raw = sum(1 for e in r.entries("antfleet/**") if e.is_raw)
        typed = sum(1 for _ in r.messages("orders/*/status", model=OrderStatus))
        rec_meta = r.metadata()["recorder"]
    assert recorded == sent
    assert typed == JUNK_STATUSES // 2
    assert raw == len(payloads) * len(hostile_keys()) + JUNK_STATUSES // 2
    assert (rec_meta["dropped"], rec_meta["failed"]) == ("0", "0")
    assert main(["log", "info", str(out)]) == 0
    assert "recorder:  0 dropped" in capsys.readouterr().out
    with capsys.disabled():
        print(f"\nrecorder survived {len(payloads)} hostile kinds x {len(hostile_keys())} keys "
              f"and {JUNK_STATUSES} junk status keys: {sum(sent.values())} publications, "
              f"{len(plain)} messages in the file ({raw} raw), {channels} channels; "
              f"{final[0]}")
