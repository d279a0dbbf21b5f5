"""The shared channel derivation (`fleetlog.channels`) is what the recorder writes, item for
item, so the live Foxglove server, which uses it too, streams what a run file holds."""

from __future__ import annotations

import io
import math

from mcap.reader import make_reader

from fleetlog.channels import FleetChannels, Item, Note, Out
from fleetlog.foxglove import MAP_TOPIC, PLAN_TOPIC_PREFIX, ROBOTS_TOPIC, TF_TOPIC
from fleetlog.record import RunWriter
from schemas.config import FleetConfig, RobotConfig
from schemas.robot import Pose2D, RobotMode, RobotState
from tests.fleetlog.samples import FLEET, KEYS, every_message

T0 = 1_700_000_000_000_000_000
CFG = FleetConfig(fleet=FLEET, robots=[RobotConfig(robot_id="r1", start=Pose2D(x=0, y=0))])


def _inputs() -> list[tuple[str, bytes | bool]]:
    """Every message type, junk, a state naming another robot, and liveliness."""
    moving = RobotState(stamp=9.0, robot_id="r1", pose=Pose2D(x=2.0, y=1.0, theta=math.pi / 2),
                        speed=0.5, mode=RobotMode.MOVING)
    return [
        (KEYS.robot_alive("r1"), True),
        *[(k, m.to_bytes()) for k, m in every_message()],
        (KEYS.robot_state("r1"), moving.to_bytes()),
        (KEYS.robot_state("r2"), moving.to_bytes()),  # names r1: no drawing
        (KEYS.robot_state("r3"), b"\xff not json"),
        (KEYS.order_status("o9"), b'{"order_id": "other"}'),
        (f"antfleet/{FLEET}/" + "k" * 300, b"{}"),
        (KEYS.robot_alive("r1"), False),
    ]


def _feed(target: FleetChannels | RunWriter) -> list[Item]:
    items: list[Item] = []
    for i, (key, what) in enumerate(_inputs()):
        t = T0 + i
        if isinstance(target, RunWriter):
            if isinstance(what, bool):
                target.write_liveliness(key, what, t)
            else:
                target.write_sample(key, what, t)
        elif isinstance(what, bool):
            items += target.liveliness(key, what, t)
        else:
            items += target.sample(key, what, t)
    return items


def test_the_recorder_writes_exactly_what_the_shared_derivation_gives() -> None:
    """Same topics, encodings, schemas, metadata, bytes and times, in the same order."""
    items = _feed(FleetChannels(FLEET, CFG))
    buf = io.BytesIO()
    w = RunWriter(buf, fleet=FLEET, config=CFG)
    _feed(w)
    w.close()
    buf.seek(0)
    written = [(c.topic, c.message_encoding, s.name if s else None,
                s.data if s else b"", dict(c.metadata), m.data, m.log_time, m.publish_time)
               for s, c, m in make_reader(buf).iter_messages(log_time_order=False)]
    outs = [o for o in items if isinstance(o, Out)]
    assert written == [(o.topic, o.encoding, o.schema,
                        o.schema_data() if o.schema_data else b"", dict(o.metadata or {}),
                        o.data, o.log_time_ns, o.publish_ns) for o in outs]
    topics = {o.topic for o in outs}
    assert {MAP_TOPIC, ROBOTS_TOPIC, TF_TOPIC, PLAN_TOPIC_PREFIX + "r1"} <= topics
    buf.seek(0)
    meta = {r.name for r in make_reader(buf).iter_metadata()}
    assert {n.name for n in items if isinstance(n, Note)} <= meta  # map, fleet_clock
    assert w.stats.derived == sum(o.role == "derived" for o in outs)
    assert w.stats.raw == sum(o.raw for o in outs) == 1


def test_the_derivation_never_raises_on_junk() -> None:
    """Hostile payloads on every kind of key give a bus message each and nothing else."""
    ch = FleetChannels(FLEET)
    junk = [b"", b"\x00" * 10, b"[" * 100_000, b'{"robot_id": 1, "pose": "x"}', b"1e999",
            b'{"width": 1e12, "height": 1e12, "occupancy_rle": [1]}', b"null"]
    for key in (KEYS.robot_state("r1"), KEYS.robot_plan("r1"), KEYS.map(),
                KEYS.fleet_status(), KEYS.order_status("o1"), "antfleet/other/x"):
        for payload in junk:
            items = ch.sample(key, payload, T0)
            assert [o.role for o in items if isinstance(o, Out)] in (["bus"], ["keyed"])
    assert ch.clock is None
