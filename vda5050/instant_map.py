"""Cancel and pause as `instantActions` (6.8.1, 6.9).

cancelOrder and startPause are HARD (nothing else runs, the vehicle stops); stopPause
and the requests are NONE. Each action id is `<actionType>.<headerId>` unless given:
unique per connection, since headerId counts per topic.
"""

from __future__ import annotations

from vda5050.messages.common import Action, BlockingType
from vda5050.messages.instant_actions import InstantActions
from vda5050.topics import HeaderFields

CANCEL_ORDER = "cancelOrder"
START_PAUSE = "startPause"
STOP_PAUSE = "stopPause"
STATE_REQUEST = "stateRequest"
FACTSHEET_REQUEST = "factsheetRequest"

_BLOCKING = {
    CANCEL_ORDER: BlockingType.HARD,
    START_PAUSE: BlockingType.HARD,
    STOP_PAUSE: BlockingType.NONE,
    STATE_REQUEST: BlockingType.NONE,
    FACTSHEET_REQUEST: BlockingType.NONE,
}


def instant(header: HeaderFields, action_type: str, action_id: str | None = None,
            description: str | None = None) -> InstantActions:
    """One predefined parameterless instant action."""
    action = Action(actionType=action_type,
                    actionId=action_id or f"{action_type}.{header.headerId}",
                    actionDescription=description, blockingType=_BLOCKING[action_type])
    return InstantActions(**header.fields(), actions=[action])


def cancel_order(header: HeaderFields, action_id: str | None = None,
                 reason: str | None = None) -> InstantActions:
    """Stop as soon as possible and drop the order; its pending actions report FAILED."""
    return instant(header, CANCEL_ORDER, action_id, reason)


def start_pause(header: HeaderFields, action_id: str | None = None) -> InstantActions:
    return instant(header, START_PAUSE, action_id)


def stop_pause(header: HeaderFields, action_id: str | None = None) -> InstantActions:
    return instant(header, STOP_PAUSE, action_id)


def factsheet_request(header: HeaderFields, action_id: str | None = None) -> InstantActions:
    return instant(header, FACTSHEET_REQUEST, action_id)


def state_request(header: HeaderFields, action_id: str | None = None) -> InstantActions:
    return instant(header, STATE_REQUEST, action_id)


__all__ = [
    "CANCEL_ORDER", "FACTSHEET_REQUEST", "START_PAUSE", "STATE_REQUEST", "STOP_PAUSE",
    "cancel_order", "factsheet_request", "instant", "start_pause", "state_request", "stop_pause",
]
