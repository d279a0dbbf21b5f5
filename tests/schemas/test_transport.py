"""Session settings: every path antfleet sets is one zenoh knows."""

from __future__ import annotations

import zenoh

from schemas.transport import LEASE_MS, SessionSettings


def test_every_setting_lands_in_a_zenoh_config() -> None:
    """zenoh.Config raises for a path it does not know: a renamed key fails here, not as
    a setting silently left at zenoh's default."""
    conf = zenoh.Config()
    for path, value in SessionSettings(connect=("tcp/127.0.0.1:7447",)).entries():
        conf.insert_json5(path, value)
    assert conf.get_json("transport/link/tx/lease") == str(LEASE_MS)
