"""`antfleet live`: the running fleet as a Foxglove WebSocket server, with a run file's channels.

A Zenoh client of the fleet that subscribes as the recorder does (everything under
`antfleet/<fleet>/**`, liveliness with history, a `map` query at start, asked again every
5 s until a map comes), and serves what it hears with `foxglove-sdk`'s WebSocket server
(subprotocol `foxglove.sdk.v1`). Every sample goes through `fleetlog.channels.FleetChannels`,
the code the MCAP recorder writes with, so the live topics, schemas and message bytes are a
run file's: the bus topics as `json` with `jsonschema` schemas (raw and keyed channels for
what is not valid), and `/foxglove/map`, `/foxglove/robots`, `/foxglove/tf`,
`/foxglove/plans/<robot>`. Metadata records (map, clock) are a run file's only.

One subscription more than the recorder's: an advanced subscriber with history on
`robots/*/plan`, so a server started after the dispatcher still gets each robot's current
plan from the dispatcher's cache. Both subscribers deliver every live plan; a plan equal to
the last one on its key is sent once.

Threads: Zenoh callbacks only put samples on the recorder's bounded `SampleQueue` (a flood
costs samples, counted, never memory); the main thread drains it, derives and logs. Of the
states waiting together in the queue only each robot's newest is sent (states come in bursts
at up to 100 Hz a robot; a viewer draws far fewer). Nothing a sample holds can stop the
server: a sample that raises is counted and skipped. Messages over `MAX_MESSAGE_BYTES`
(1 MiB; maps 8 MiB) are not sent, and the SDK queues at most `BACKLOG` (256) messages for a
client that lags, so a stalled viewer costs bounded memory.

Late joiners: the SDK's server keeps no history, so a client connecting after the map was
published would never see it. The latest map (the derived grid and the raw `map` message),
every robot's scene entity (sent once per robot, at its first state) and each robot's latest
plan are re-logged on the next loop turn after any client subscribes to one of their
channels, and every `REPLAY_PERIOD_S` (2 s) anyway, with the time of sending.
"""
from __future__ import annotations

from antfleet.live.options import (
    DEFAULT_LISTEN,
    REPLAY_PERIOD_S,
    LiveError,
    LiveOptions,
    check_listen_free,
    parse_listen,
    ws_url,
)
from antfleet.live.serve import serve

__all__ = ["DEFAULT_LISTEN", "LiveError", "LiveOptions", "REPLAY_PERIOD_S", "check_listen_free",
           "parse_listen", "serve", "ws_url"]
