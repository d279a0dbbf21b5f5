"""MCAP recording, typed reading and analysis of fleet runs.

Modules (imported directly, so the recorder does not pay for numpy/fcl/matplotlib):

- `fleetlog.record`: `RunWriter`, the recorder core writing to any `IO[bytes]`; the
  run file layout (topics, schemas, times, metadata) is documented there.
- `fleetlog.recorder`: `record()`, the Zenoh shell behind `antfleet record`.
- `fleetlog.channels`: `FleetChannels`, which channel each bus sample goes to and the bytes
  on it (derived Foxglove messages included); `RunWriter` and `antfleet live` both use it.
- `fleetlog.foxglove`: derived Foxglove channels (Grid, SceneUpdate, FrameTransform,
  PosesInFrame).
- `fleetlog.reader`: `RunReader` (typed iteration by topic glob and time range),
  `run_info()` / `format_info()` behind `antfleet log info`.
- `fleetlog.scan` / `fleetlog.recover`: reading and rewriting files cut by a crash
  (`antfleet log recover`).
- `fleetlog.analyze`: KPIs with `planner.metrics` (`antfleet analyze`); `fleetlog.plots`.
"""
