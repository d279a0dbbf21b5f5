"""`antfleet live` on a real fleet (router, dispatcher, 2 agents at x20, a recorder), read by a
real WebSocket client speaking the Foxglove protocol: it advertises exactly the run file's
channels, and the map, each robot's frame transform and its movement arrive.

The live server starts with the recorder, before the dispatcher, so both hear the same
traffic; the WebSocket client joins once the fleet runs, so the map (published once, at the
dispatcher's start) reaches it only through the server's replay for late joiners.

Wire format (foxglove-sdk's server, subprotocol `foxglove.sdk.v1`, the same messages as
`foxglove.websocket.v1`): JSON text frames `serverInfo`, `advertise {channels: [...]}`;
the client sends `subscribe {subscriptions: [{id, channelId}]}`; messages come as binary
frames: opcode 0x01, subscription id u32 LE, log time u64 LE, payload.
"""

from __future__ import annotations

import json
import math
import struct
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from websockets.sync.client import ClientConnection, connect
from websockets.typing import Subprotocol

from tests.procs import free_port, spawn, stop, wait_for
from tests.reliability.harness import FLEET, Fleet, fleet, order

pytestmark = pytest.mark.e2e

SPEED = 20.0
ROBOTS = ["r1", "r2"]
# foxglove-sdk 0.30 accepts only the first (HTTP 400 for the second alone); offering both
# is what Foxglove-protocol clients do.
SUBPROTOCOLS = [Subprotocol("foxglove.sdk.v1"), Subprotocol("foxglove.websocket.v1")]
# Generous bounds for a loaded machine: the fleet itself takes a few seconds to come up.
WAIT_S = 60.0
MESSAGE_DATA = 0x01


class FoxgloveClient:
    """The client side of the protocol, enough to list channels and read messages."""

    def __init__(self, ws: ClientConnection) -> None:
        self.ws = ws
        self.channels: dict[int, dict[str, Any]] = {}
        self.subscribed: dict[int, str] = {}  # subscription id -> topic
        self.server_info: dict[str, Any] | None = None

    def topics(self) -> set[str]:
        return {c["topic"] for c in self.channels.values()}

    def read(self, timeout: float) -> tuple[str, int, bytes] | None:
        """The next message on a subscription as (topic, log time, payload); control
        frames in between are taken in. None if nothing came within `timeout`."""
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            try:
                frame = self.ws.recv(timeout=left)
            except TimeoutError:
                return None
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg["op"] == "serverInfo":
                    self.server_info = msg
                elif msg["op"] == "advertise":
                    self.channels.update({c["id"]: c for c in msg["channels"]})
                elif msg["op"] == "unadvertise":
                    for cid in msg["channelIds"]:
                        self.channels.pop(cid, None)
                continue
            assert frame[0] == MESSAGE_DATA, f"unexpected binary opcode {frame[0]}"
            sub, log_time = struct.unpack_from("<IQ", frame, 1)
            return self.subscribed[sub], log_time, bytes(frame[13:])
        return None

    def subscribe(self, topics: set[str]) -> None:
        subs = []
        for cid, c in self.channels.items():
            if c["topic"] in topics and c["topic"] not in self.subscribed.values():
                sid = len(self.subscribed) + 1
                self.subscribed[sid] = c["topic"]
                subs.append({"id": sid, "channelId": cid})
        if subs:
            self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))


def recorded_channels(run: Path) -> dict[str, tuple[str, str, str]]:
    """topic -> (message encoding, schema name, schema) of every channel in the run file."""
    with open(run, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None, "the run file has no summary"
    out = {}
    for c in summary.channels.values():
        s = summary.schemas.get(c.schema_id)
        out[c.topic] = (c.message_encoding, s.name if s else "", s.data.decode() if s else "")
    return out


def nearest_stations(f: Fleet) -> dict[str, str]:
    """For each robot, the station (not a dock) nearest to where it stands, all different."""
    stations = [s for s in f.client.fleet_map().stations if not s.name.startswith("dock")]
    with f.watch.lock:
        poses = {rid: st.pose for rid, (_, st) in f.watch.states.items()}
    picked: dict[str, str] = {}
    for rid in ROBOTS:
        p = poses[rid]
        free = [s for s in stations if s.name not in picked.values()]
        picked[rid] = min(free, key=lambda s: math.hypot(s.x - p.x, s.y - p.y)).name
    return picked


def test_live_serves_the_recorders_channels_and_moving_robots(tmp_path: Path) -> None:
    """Advertised topics = the run file's; map, a tf per robot and its movement arrive."""
    run = tmp_path / "run.mcap"
    log = tmp_path / "live.log"
    port = free_port()
    live: list[subprocess.Popen[bytes]] = []

    def start_live(f: Fleet) -> None:
        live.append(spawn(["live", "--listen", f"127.0.0.1:{port}", "--connect", f.endpoint,
                           "--fleet", FLEET, "--config", str(f.config)], log))
        wait_for(lambda: "antfleet live: fleet" in log.read_text(errors="replace")
                 or live[0].poll() is not None, WAIT_S, "the live server to listen")
        assert live[0].poll() is None, log.read_text()

    t0 = time.monotonic()
    try:
        with fleet(tmp_path, len(ROBOTS), SPEED, record=run, before_dispatcher=start_live) as f:
            t_ready = time.monotonic()
            text = log.read_text()
            assert f"ws://127.0.0.1:{port}" in text and "Foxglove" in text, text
            with connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS,
                         open_timeout=WAIT_S, max_size=None) as ws:
                client = FoxgloveClient(ws)
                wait_for(lambda: client.read(0.2) is None and
                         {"/foxglove/map", "/foxglove/tf"} <= client.topics(), WAIT_S,
                         "the map and tf channels to be advertised")  # read: nothing subscribed
                assert client.server_info is not None
                client.subscribe({"/foxglove/map", "/foxglove/tf"})
                for rid, station in nearest_stations(f).items():
                    f.client.submit(order(f"live-{rid}", station, latest=900.0))

                got_map = False
                first: dict[str, tuple[float, float]] = {}
                moved: set[str] = set()
                deadline = time.monotonic() + WAIT_S
                while (not got_map or moved != set(ROBOTS)) and time.monotonic() < deadline:
                    msg = client.read(1.0)
                    if msg is None:
                        continue
                    topic, _, payload = msg
                    body = json.loads(payload)
                    if topic == "/foxglove/map":
                        got_map = body["frame_id"] == "map" and body["column_count"] > 0
                    elif topic == "/foxglove/tf":
                        rid = body["child_frame_id"]
                        xy = (body["translation"]["x"], body["translation"]["y"])
                        if first.setdefault(rid, xy) != xy:
                            moved.add(rid)
                t_flow = time.monotonic()
                assert got_map, "no /foxglove/map message reached a late-joining client"
                assert set(first) == set(ROBOTS), f"tf for {sorted(first)} only"
                assert moved == set(ROBOTS), f"only {sorted(moved)} moved in {WAIT_S:g} s"

                f.wait_final([f"live-{rid}" for rid in ROBOTS], WAIT_S)
                end = time.monotonic() + 1.0  # take in advertisements of the last messages
                while time.monotonic() < end:
                    client.read(end - time.monotonic())
                advertised = {c["topic"]: (c["encoding"], c["schemaName"], c["schema"])
                              for c in client.channels.values()}
            code = stop(live[0])
            assert code == 0, f"live server exited {code} on SIGINT\n{log.read_text()}"
    finally:
        for p in live:
            stop(p)
        print(log.read_text(errors="replace")[-2000:])
    recorded = recorded_channels(run)
    assert advertised == recorded
    assert {"/foxglove/robots", "/foxglove/tf", "/foxglove/map",
            "/foxglove/plans/r1", "/foxglove/plans/r2"} <= set(advertised)
    print(f"\nfleet up {t_ready - t0:.1f} s, map + tf movement {t_flow - t_ready:.1f} s, "
          f"{len(advertised)} channels, total {time.monotonic() - t0:.1f} s")
