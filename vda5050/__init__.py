"""VDA 5050 2.1.0 for antfleet: message models and the pure mappings of the bridge.

`messages` holds the models (field names as the spec's); `topics` the MQTT topics and
headers; `order_map` plans to orders (base, horizon, stitching); `state_map` states to
`RobotState` and task signals; `connection_map` liveliness; `instant_map` cancel and
pause; `factsheet_check` a factsheet against the config; `parse` untrusted bytes.
Nothing here does I/O: the bridge process (stage 2) owns the MQTT and Zenoh sessions.
"""

from vda5050.connection_map import Link, LinkChange, connection, link_of
from vda5050.errors import (
    BaseChanged,
    PayloadTooLarge,
    PlanNotMappable,
    PositionUnknown,
    TopicError,
    VdaDecodeError,
    VdaError,
)
from vda5050.factsheet_check import Mismatch, check_factsheet
from vda5050.instant_map import cancel_order, start_pause, stop_pause
from vda5050.order_map import (
    OrderSettings,
    OrderTrack,
    base_change,
    granted_base_end,
    new_order,
    removed_work,
    replace_order,
    stitch,
)
from vda5050.parse import parse, parse_message
from vda5050.state_map import StateReading, TaskOutcome, TaskSignal, read_state, task_signals
from vda5050.topics import HeaderFields, HeaderStamper, Topic, parse_topic, topic

__all__ = [
    "BaseChanged", "HeaderFields", "HeaderStamper", "Link", "LinkChange", "Mismatch",
    "OrderSettings", "OrderTrack", "PayloadTooLarge", "PlanNotMappable", "PositionUnknown",
    "StateReading", "TaskOutcome", "TaskSignal", "Topic", "TopicError", "VdaDecodeError",
    "VdaError", "base_change", "cancel_order", "check_factsheet", "connection",
    "granted_base_end", "link_of", "new_order", "parse", "parse_message", "parse_topic",
    "read_state", "removed_work", "replace_order", "start_pause", "stitch", "stop_pause",
    "task_signals",
    "topic",
]
