"""Topics `uagv/v2/<manufacturer>/<serialNumber>/<topic>` and headers."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta, timezone

import pytest

from tests.vda5050.conftest import OUR_TIMESTAMP
from vda5050.errors import TopicError, VdaError
from vda5050.messages.common import UINT32_MAX
from vda5050.topics import (
    HeaderStamper,
    Topic,
    parse_timestamp,
    parse_topic,
    subscription,
    timestamp,
    topic,
)


def test_topic_is_built_and_parsed_back() -> None:
    """6.3's example: uagv/v2/KIT/0001/order."""
    name = topic("KIT", "0001", Topic.ORDER)
    assert name == "uagv/v2/KIT/0001/order"
    parsed = parse_topic(name)
    assert (parsed.manufacturer, parsed.serial_number, parsed.topic) == ("KIT", "0001",
                                                                         Topic.ORDER)
    assert str(parsed) == name


def test_subscriptions_select_every_agv() -> None:
    assert subscription(Topic.STATE) == "uagv/v2/+/+/state"
    assert subscription(Topic.CONNECTION, "KIT") == "uagv/v2/KIT/+/connection"


@pytest.mark.parametrize("name", [
    "uagv/v2/KIT/0001", "uagv/v1/KIT/0001/state", "other/v2/KIT/0001/state",
    "uagv/v2/KIT/0001/status", "uagv/v2//0001/state", "uagv/v2/KIT/00 01/state",
    "uagv/v2/KIT/0001/state/x", "uagv/v2/K$T/0001/state", "uagv/v2/KIT/a+b/state",
])
def test_foreign_topics_are_refused(name: str) -> None:
    with pytest.raises(TopicError):
        parse_topic(name)


@pytest.mark.parametrize("manufacturer, serial", [("K/T", "1"), ("KIT", "a/b"), ("", "1"),
                                                  ("KIT", ""), ("KIT", "#")])
def test_a_level_with_a_separator_or_wildcard_is_refused(manufacturer: str, serial: str) -> None:
    with pytest.raises(TopicError):
        topic(manufacturer, serial, Topic.STATE)


def test_timestamp_is_utc_with_milliseconds() -> None:
    """YYYY-MM-DDTHH:mm:ss.fffZ, converted to UTC."""
    cest = timezone(timedelta(hours=2))
    text = timestamp(datetime(2017, 4, 15, 13, 40, 3, 123456, tzinfo=cest))
    assert text == "2017-04-15T11:40:03.123Z"
    assert OUR_TIMESTAMP.match(text)
    assert parse_timestamp(text) == datetime(2017, 4, 15, 11, 40, 3, 123000, tzinfo=UTC)
    assert parse_timestamp("2017-04-15T11:40:03.12Z").microsecond == 120000
    with pytest.raises(ValueError):
        timestamp(datetime(2017, 4, 15))
    with pytest.raises(VdaError):
        parse_timestamp("2017-04-15T11:40:03")


def test_header_ids_count_per_topic() -> None:
    """headerId increases by 1 per message on each topic, independently, from 0."""
    st = HeaderStamper("KIT", "0001")
    now = datetime(2026, 1, 1, tzinfo=UTC)
    ids = [st.stamp(Topic.ORDER, now).headerId for _ in range(3)]
    assert ids == [0, 1, 2]
    assert st.stamp(Topic.INSTANT_ACTIONS, now).headerId == 0
    h = st.stamp(Topic.ORDER, now)
    assert (h.headerId, h.version, h.manufacturer, h.serialNumber) == (3, "2.1.0", "KIT",
                                                                       "0001")
    st._next[Topic.STATE] = UINT32_MAX
    assert [st.stamp(Topic.STATE, now).headerId for _ in range(2)] == [UINT32_MAX, 0]
