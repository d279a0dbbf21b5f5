"""How long reading and analysing a 100k-message run takes (target: seconds, not minutes).

Generates a synthetic run through the real recorder core (`RunWriter`, Foxglove
channels on): R robots driving rectilinear legs at 10 Hz fleet time, orders with
status transitions, plans, task and conflict events, 1 Hz fleet status. Then times
a raw pass (no decoding), a fully typed pass (pydantic on every message, for
comparison), `load_run` (the analysis' decoding pass) and `analyze`.

    .venv/bin/python -m benchmarks.analyze_bench [--messages 100000] [--robots 8]

Prints a table and writes bench-out/analyze_bench.json. The machine is shared, so
timings are noisy; the median of --repeat runs is reported.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.common import median_seconds, print_table, write_json
from fleetlog.analyze import analyze, load_run
from fleetlog.reader import RunReader
from fleetlog.record import RunWriter
from schemas.config import FleetConfig, RobotConfig
from schemas.fleet import FleetClock, FleetStatus
from schemas.keys import FleetKeys
from schemas.orders import OrderState, OrderStatus, TaskState, TaskStatus, TimeWindow
from schemas.robot import (
    EventKind,
    Plan,
    PlanTask,
    Pose2D,
    RobotEvent,
    RobotMode,
    RobotState,
    Waypoint,
)

FLEET = "bench"
EPOCH_NS = 1_700_000_000_000_000_000


def generate(path: Path, n_messages: int, n_robots: int, seed: int = 7) -> dict[str, int]:
    """Write a synthetic run of about `n_messages` bus messages; returns counts by kind."""
    rng = np.random.default_rng(seed)
    keys = FleetKeys(FLEET)
    cfg = FleetConfig(
        fleet=FLEET,
        robots=[
            RobotConfig(robot_id=f"r{i}", start=Pose2D(x=1.0 + 2 * i, y=1.0))
            for i in range(n_robots)
        ],
    )
    # Budget: ~88% states, the rest orders/plans/events/status (a busy fleet's mix).
    n_states = int(n_messages * 0.88) // n_robots
    duration = n_states * 0.1
    events: list[tuple[float, str, bytes]] = []
    counts = {"state": 0, "order_status": 0, "plan": 0, "event": 0, "fleet_status": 0}
    for r in range(n_robots):
        rid = f"r{r}"
        x, y, th = 1.0 + 2 * r, 1.0, 0.0
        t, leg_left, heading = 0.0, 0.0, 0.0
        for _ in range(n_states):
            if leg_left <= 0:  # new leg: turn in place to a new axis direction
                heading = float(rng.choice([0.0, math.pi / 2, math.pi, -math.pi / 2]))
                leg_left = float(rng.uniform(1.0, 6.0))
            step = 0.1
            nx, ny = x + step * math.cos(heading), y + step * math.sin(heading)
            if not (0.5 < nx < 19.5 and 0.5 < ny < 19.5):
                leg_left = 0.0
                nx, ny = x, y
            x, y, th = nx, ny, heading
            leg_left -= step
            s = RobotState(
                stamp=t,
                robot_id=rid,
                pose=Pose2D(x=x, y=y, theta=th),
                speed=1.0,
                mode=RobotMode.MOVING,
            )
            events.append((t, keys.robot_state(rid), s.to_bytes()))
            counts["state"] += 1
            t += 0.1
    rest = n_messages - counts["state"]
    n_status = int(duration)
    for k in range(n_status):
        st = FleetStatus(stamp=float(k), fleet=FLEET, clock=FleetClock(epoch=1.7e9, speed=1.0))
        events.append((float(k), keys.fleet_status(), st.to_bytes()))
    counts["fleet_status"] = n_status
    n_orders = max(1, (rest - n_status) // 7)  # per order: 3 statuses, 1 plan, 3 events
    for o in range(n_orders):
        oid, rid = f"o{o}", f"r{o % n_robots}"
        t0 = float(rng.uniform(0, duration * 0.9))
        win = TimeWindow(earliest=t0, latest=t0 + 60.0)
        arrive = t0 + float(rng.uniform(5, 80))
        done = arrive + 2.0
        on_time = arrive <= win.latest
        pend = [TaskStatus(task_id="t", station="s", window=win, state=TaskState.PENDING)]
        fin = [
            TaskStatus(
                task_id="t",
                station="s",
                window=win,
                robot_id=rid,
                arrived_at=arrive,
                done_at=done,
                state=TaskState.DONE if on_time else TaskState.LATE,
            )
        ]
        final = OrderState.COMPLETED if on_time else OrderState.LATE
        steps = [
            (t0, OrderState.ACCEPTED, pend),
            (t0 + 0.2, OrderState.PLANNED, pend),
            (done, final, fin),
        ]
        for ts, state, tasks in steps:
            os_ = OrderStatus(stamp=ts, order_id=oid, state=state, tasks=tasks)
            events.append((ts, keys.order_status(oid), os_.to_bytes()))
        wps = [
            Waypoint(x=1.0, y=1.0, theta=0.0, t=t0 + 0.2),
            Waypoint(x=5.0, y=1.0, theta=0.0, t=arrive),
        ]
        plan = Plan(
            stamp=t0 + 0.2,
            robot_id=rid,
            plan_id=f"p{o}",
            revision=0,
            waypoints=wps,
            tasks=[PlanTask(task_id="t", order_id=oid, waypoint_index=1, window=win)],
        )
        events.append((t0 + 0.2, keys.robot_plan(rid), plan.to_bytes()))
        for ts, kind in (
            (arrive, EventKind.TASK_ARRIVED),
            (done, EventKind.TASK_DONE),
            (arrive - 1.0, EventKind.CONFLICT_DETECTED),
        ):
            events.append(
                (
                    ts,
                    keys.robot_events(rid),
                    RobotEvent(
                        stamp=max(ts, 0.0), robot_id=rid, kind=kind, task_id="t", order_id=oid
                    ).to_bytes(),
                )
            )
        counts["order_status"] += 3
        counts["plan"] += 1
        counts["event"] += 3
    events.sort(key=lambda e: e[0])
    with open(path, "wb") as fh:
        w = RunWriter(fh, fleet=FLEET, config=cfg)
        for i, (ts, key, payload) in enumerate(events):
            w.write_sample(key, payload, EPOCH_NS + int(ts * 1e9) + i)
            if i % 5000 == 0:
                w.flush()
        w.close()
    counts["total"] = sum(counts.values())
    return counts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--messages", type=int, default=100_000)
    ap.add_argument("--robots", type=int, default=8)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        t0 = time.perf_counter()
        counts = generate(path, args.messages, args.robots)
        t_write = time.perf_counter() - t0
        size = os.path.getsize(path)

        def raw_pass() -> int:
            with RunReader(path) as r:
                return sum(1 for _ in r.entries(log_time_order=False))

        def ordered_pass() -> int:
            with RunReader(path) as r:
                return sum(1 for _ in r.entries())

        def typed_pass() -> int:
            with RunReader(path) as r:
                return sum(1 for _ in r.messages())

        t_raw, _ = median_seconds(raw_pass, args.repeat)
        t_ordered, _ = median_seconds(ordered_pass, args.repeat)
        t_typed, _ = median_seconds(typed_pass, args.repeat)
        t_load, _ = median_seconds(lambda: load_run(path), args.repeat)
        run = load_run(path)
        t_an, _ = median_seconds(lambda: analyze(run), args.repeat)
        a = analyze(run)
    records = a.info.messages
    rows = [
        {"step": "generate+write (RunWriter, foxglove on)", "seconds": t_write},
        {"step": "read all records, file order, no decoding", "seconds": t_raw},
        {"step": "read all records, log-time order (mcap heap)", "seconds": t_ordered},
        {"step": "read all, pydantic-validate every message", "seconds": t_typed},
        {"step": "load_run (json states, models for the rest)", "seconds": t_load},
        {"step": "analyze (metrics, tasks, clearance)", "seconds": t_an},
        {"step": "read + analyze (antfleet analyze)", "seconds": t_load + t_an},
    ]
    print(
        f"bus messages {counts['total']}, records in file {records} (with derived "
        f"Foxglove channels), {args.robots} robots, file {size / 1e6:.2f} MB"
    )
    print_table(rows, ["step", "seconds"])
    print(
        f"fleet: distance {a.fleet.distance_m:.1f} m, tasks {a.fleet.tasks}, "
        f"completion {a.fleet.completion_pct:.1f} %, min clearance "
        f"{a.clearance.distance if a.clearance else float('nan'):.3f} m"
    )
    out = write_json(
        "analyze_bench",
        {
            "bus_messages": counts,
            "records_in_file": records,
            "robots": args.robots,
            "file_bytes": size,
            "bytes_per_bus_message": size / counts["total"],
            "seconds": {r["step"]: r["seconds"] for r in rows},
            "repeat": args.repeat,
            "note": "median of repeats on a shared 2-core machine; noisy",
        },
    )
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
