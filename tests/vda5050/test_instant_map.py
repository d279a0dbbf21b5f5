"""Cancel, pause and requests as instantActions."""

from __future__ import annotations

from tests.vda5050.conftest import Check
from tests.vda5050.samples import NOW
from vda5050.instant_map import cancel_order, factsheet_request, start_pause, stop_pause
from vda5050.topics import HeaderStamper, Topic


def test_instant_actions_are_schema_valid(schema_valid: Check) -> None:
    st_ = HeaderStamper("antfleet", "r1")
    made = [f(st_.stamp(Topic.INSTANT_ACTIONS, NOW))
            for f in (cancel_order, start_pause, stop_pause, factsheet_request)]
    for msg in made:
        schema_valid("instantActions", msg)
    assert [m.actions[0].actionType for m in made] == ["cancelOrder", "startPause", "stopPause",
                                                       "factsheetRequest"]
    assert len({m.actions[0].actionId for m in made}) == 4
    assert made[0].actions[0].blockingType.value == "HARD"
