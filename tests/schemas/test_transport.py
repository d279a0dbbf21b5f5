"""Session settings: every path antfleet sets is one zenoh knows, with antfleet's value."""

from __future__ import annotations

import json

import zenoh

from schemas.transport import DATA_QUEUE_BATCHES, DROP_WAIT_US, SessionSettings


def test_every_setting_lands_in_a_zenoh_config() -> None:
    """zenoh.Config raises for a path it does not know: a renamed key fails here, not as
    a silently default queue under load."""
    conf = zenoh.Config()
    for path, value in SessionSettings(connect=("tcp/127.0.0.1:7447",)).entries():
        conf.insert_json5(path, value)
    queue = json.loads(conf.get_json("transport/link/tx/queue"))
    assert queue["size"]["data"] == DATA_QUEUE_BATCHES == 8
    assert queue["congestion_control"]["drop"]["wait_before_drop"] == DROP_WAIT_US == 20_000
