"""Fleet load: intake, planning and recording with 10 to 100 robots on two shared cores.

Per level of N robots (default 10, 20, 50, 100) it starts on loopback an
`antfleet router`, an `antfleet dispatcher` (journal on), an `antfleet record`
and the robots, then submits one-task orders at rising rates and measures:

- intake reply latency (query sent -> reply received) p50/p99;
- accept -> plan latency: accept reply received -> first plan on the bus that
  carries the order's task, p50/p99 (a new order starts a run at once, or hurries
  the one under way, so this is mostly one planning run: legs, ACO, reservations);
- replan latency: a replan_requested event put on a busy robot's events key ->
  the next plan revision for that robot;
- CPU per process over the measured window, from /proc/<pid>/stat utime+stime
  (the dispatcher's figure includes its planner worker process), in % of one core;
- messages published vs recorded: the simulated robots count their RobotState
  puts, the MCAP written by `antfleet record` is read back with fleetlog.

Robots: up to REAL_AGENTS real `antfleet agent` processes; the rest are simulated
by one load-generator process (this module's `sim` mode) that holds a liveliness
token per robot, follows its plans by interpolating the waypoints in time and
publishes RobotState at 10 Hz for each. A hundred real agent processes do not
fit two cores. The fleet runs at speed 1.0, so "10 Hz" is 10 Hz wall per robot.

Separately, planning time against tasks and robots: `planner.api.plan` offline on
the paper's map with the dispatcher's default ACO settings, as a table and a curve
(bench-out/fleet_load_planning.png).

Targets (issue 17), for the levels that run: reply p99 < 20 ms at 20 robots and
< 50 ms at 200; accept -> first plan p99 < 100 ms at 20 robots with 200 open tasks
and < 250 ms at 200 robots with 1,000; dispatcher CPU below one core at 200 robots;
no state lost at 200 robots x 10 Hz; and 100 robots at 10 Hz recorded with no loss.
Each is reported PASS or MISS. Open orders come from `fleet/status`; planning run
times from the dispatcher's exit line; dispatcher RSS (with its planner worker) is
sampled during the stream. `--sustained` is issue 17's stream: 20, 100 and 200
robots, 4 orders/s for 5 minutes each, after a backlog of one-task orders (1,000 at
200 robots, 200 at 20: the stream alone stays below the targets' open counts); the
accept -> plan targets are taken over the orders accepted with at least the target's
open count (200 at 20 robots, 1,000 at 200). The open orders and the latency against
them are plotted in bench-out/fleet_load_open.png.
Writes bench-out/fleet_load.json and bench-out/fleet_load.md. The machine is
shared (2 cores, other work running): timings are noisy.

    .venv/bin/python -m benchmarks.fleet_load [--quick | --sustained] [--levels 10,20,50,100]
"""

from __future__ import annotations

import argparse
import bisect
import json
import math
import os
import queue
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import OUT_DIR, print_table, write_json
from fleetbus import open_session
from planner.motion import wrap_angle
from schemas.config import (
    AcoConfig,
    DispatcherConfig,
    FleetConfig,
    Footprint,
    PlannerConfig,
    RobotConfig,
)
from schemas.fleet import FleetClock
from schemas.keys import FleetKeys
from schemas.orders import Order, TaskSpec, TimeWindow
from schemas.robot import EventKind, Plan, Pose2D, RobotEvent, RobotMode, RobotState
from schemas.transport import SessionSettings

FLEET = "load"
KEYS = FleetKeys(FLEET)
REAL_AGENTS = 4
STATE_HZ = 10.0
SPEED = 1.0
TARGET_REPLY_P99_MS = 50.0
# `--sustained`: a backlog submitted before the stream, so the targets' open tasks are
# reached: 1,000 at 200 robots (the stream alone peaked at 81 open orders there) and
# 200 at 20 (the stream alone peaked at 144 once quick runs got fast). Its tasks are
# the stream's kind: a backlog of 30 s tasks overloaded the fleet (open orders grew to
# 2,000, and at 20 robots orders waited minutes outside the horizon), which measures
# the overload, not the planner. Since 603a073 the stream alone keeps 20 robots busy
# (192-387 open at peak), and there even this backlog overloads the fleet (678 open,
# 2026-12-21): the 20-robot row then measures the queue; `--backlog 0` is beside it.
BACKLOG = {20: 200, 200: 1000}
BACKLOG_SERVICE_S = 2.0
OPEN_TARGET = {20: 200, 200: 1000}  # the targets' "with N open tasks"
TARGET_PLAN_P99_MS = 200.0
PLAN_TARGET_ROBOTS = 20
RECORD_TARGET_ROBOTS = 100
REPLAN_TRIALS = 5
CLK_TCK = os.sysconf("SC_CLK_TCK")


def pct(xs: Sequence[float], q: float) -> float:
    """The q-quantile by nearest rank (NaN for no samples)."""
    if not xs:
        return float("nan")
    s = sorted(xs)
    return s[min(len(s) - 1, max(0, round(q * (len(s) - 1))))]


# --- the map and where robots stand -----------------------------------------------------

def paper_roadmap() -> Any:
    from planner.maps import load_map
    from planner.roadmap import build_roadmap
    from schemas.mapspec import RoadmapSpec, WarehouseMapSpec

    return build_roadmap(load_map(WarehouseMapSpec()), Footprint(), RoadmapSpec())


def spread_starts(roadmap: Any, n: int, keep_off: float = 1.2) -> list[tuple[float, float]]:
    """`n` roadmap nodes spread out by farthest-point sampling, away from every station
    (a robot parked on a station would block its tasks)."""
    pos = np.asarray(roadmap.positions, dtype=float)
    st = pos[list(roadmap.stations.values())]
    far = np.min(np.hypot(pos[:, None, 0] - st[None, :, 0], pos[:, None, 1] - st[None, :, 1]),
                 axis=1) > keep_off
    cand = pos[far]
    picked = [int(np.argmin(cand[:, 0] + cand[:, 1]))]
    d = np.hypot(cand[:, 0] - cand[picked[0], 0], cand[:, 1] - cand[picked[0], 1])
    while len(picked) < n:
        i = int(np.argmax(d))
        picked.append(i)
        d = np.minimum(d, np.hypot(cand[:, 0] - cand[i, 0], cand[:, 1] - cand[i, 1]))
    return [(float(cand[i, 0]), float(cand[i, 1])) for i in picked]


def fleet_config(starts: list[tuple[float, float]]) -> FleetConfig:
    return FleetConfig(
        fleet=FLEET, speed=SPEED,
        robots=[RobotConfig(robot_id=f"r{i + 1:03d}", start=Pose2D(x=x, y=y))
                for i, (x, y) in enumerate(starts)],
        planner=PlannerConfig(aco=AcoConfig(time_limit_s=0.1, no_improvement=50)),
        dispatcher=DispatcherConfig(planning_tick_s=0.1))


# --- the load generator (a separate process) ---------------------------------------------

@dataclass
class SimRobot:
    """A robot that is wherever its plan says it is at time t (no conflicts, no faults)."""

    robot_id: str
    x: float
    y: float
    plan: Plan | None = None
    times: list[float] = field(default_factory=list)

    def adopt(self, plan: Plan) -> None:
        if self.plan is None or plan.revision > self.plan.revision:
            self.plan = plan
            self.times = [w.t for w in plan.waypoints]

    def state(self, t: float) -> RobotState:
        p = self.plan
        if p is None or not p.waypoints:
            return RobotState(stamp=t, robot_id=self.robot_id, pose=Pose2D(x=self.x, y=self.y),
                              speed=0.0, mode=RobotMode.IDLE)
        wps = p.waypoints
        i = bisect.bisect_right(self.times, t) - 1
        if i < 0:
            w, speed, mode = wps[0], 0.0, RobotMode.WAITING
            x, y = w.x, w.y
        elif i >= len(wps) - 1:
            w, speed, mode = wps[-1], 0.0, RobotMode.IDLE
            x, y = w.x, w.y
        else:
            w, nxt = wps[i], wps[i + 1]
            span = max(nxt.t - w.t, 1e-9)
            f = (t - w.t) / span
            x, y = w.x + f * (nxt.x - w.x), w.y + f * (nxt.y - w.y)
            speed = math.hypot(nxt.x - w.x, nxt.y - w.y) / span
            mode = RobotMode.MOVING if speed > 0 else RobotMode.WAITING
        self.x, self.y = x, y
        return RobotState(stamp=t, robot_id=self.robot_id,
                          pose=Pose2D(x=x, y=y, theta=wrap_angle(w.theta)),
                          speed=speed, plan_id=p.plan_id, revision=p.revision,
                          waypoint_index=max(i, 0), mode=mode)


def sim_main(argv: list[str]) -> int:
    """`python -m benchmarks.fleet_load sim CONFIG ENDPOINT EPOCH COUNTS.json ID...`"""
    from schemas.config import load_fleet_config

    cfg_path, ep, epoch, out, *ids = argv
    cfg = load_fleet_config(cfg_path)
    clock = FleetClock(epoch=float(epoch), speed=cfg.speed)
    robots = {}
    for rid in ids:
        start = cfg.robot(rid).start
        assert isinstance(start, Pose2D)
        robots[rid] = SimRobot(rid, start.x, start.y)
    counts = dict.fromkeys(ids, 0)
    inbox: queue.SimpleQueue[bytes] = queue.SimpleQueue()
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    period = 1.0 / (STATE_HZ * cfg.speed)
    with open_session(SessionSettings(connect=(ep,))) as s:
        tokens = [s.liveliness().declare_token(KEYS.robot_alive(rid)) for rid in ids]
        sub = s.declare_subscriber(KEYS.robot_plan("*"), lambda smp: inbox.put(
            smp.payload.to_bytes()))
        pubs = {rid: s.declare_publisher(KEYS.robot_state(rid)) for rid in ids}
        deadline = time.monotonic() + 20
        while not all(p.matching_status.matching for p in pubs.values()):
            if time.monotonic() > deadline or stop.is_set():
                break
            time.sleep(0.05)
        print(f"sim: {len(ids)} robots publishing at {STATE_HZ:g} Hz", flush=True)
        t_start = time.monotonic()
        nxt = time.monotonic()
        while not stop.is_set():
            while True:
                try:
                    data = inbox.get_nowait()
                except queue.Empty:
                    break
                plan = Plan.from_bytes(data)
                if plan.robot_id in robots:
                    robots[plan.robot_id].adopt(plan)
            t = clock.now()
            for rid, r in robots.items():
                pubs[rid].put(r.state(t).to_bytes())
                counts[rid] += 1
            nxt += period
            delay = nxt - time.monotonic()
            if delay < 0:
                nxt = time.monotonic()
            stop.wait(max(delay, 0.0))
        seconds = time.monotonic() - t_start
        for p in pubs.values():
            p.undeclare()
        sub.undeclare()
        for tok in tokens:
            tok.undeclare()
    Path(out).write_text(json.dumps({"counts": counts, "seconds": seconds}))
    return 0


# --- CPU from /proc ---------------------------------------------------------------------

def _proc_ticks(pid: int) -> tuple[int, int] | None:
    """(utime + stime ticks, ppid) of a process, or None once it is gone."""
    try:
        raw = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = raw[raw.rindex(")") + 2:].split()
    return int(fields[11]) + int(fields[12]), int(fields[1])


def tree_ticks(pid: int) -> int:
    """CPU ticks of a process and all its live descendants."""
    parents: dict[int, list[int]] = {}
    ticks: dict[int, int] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            got = _proc_ticks(int(d))
            if got is not None:
                ticks[int(d)] = got[0]
                parents.setdefault(got[1], []).append(int(d))
    total, todo = 0, [pid]
    while todo:
        p = todo.pop()
        total += ticks.get(p, 0)
        todo += parents.get(p, [])
    return total


# --- one level ---------------------------------------------------------------------------

@dataclass
class PlanWatch:
    """Plans seen on the bus, parsed off the zenoh thread; first sighting per order."""

    first_plan: dict[str, float] = field(default_factory=dict)
    seen_at: list[float] = field(default_factory=list)
    latest: dict[str, tuple[float, Plan]] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)
    inbox: queue.SimpleQueue[tuple[float, bytes] | None] = field(
        default_factory=queue.SimpleQueue)

    def on_sample(self, s: Any) -> None:
        self.inbox.put((time.perf_counter(), s.payload.to_bytes()))

    def run(self) -> None:
        while (item := self.inbox.get()) is not None:
            t, data = item
            plan = Plan.from_bytes(data)
            with self.lock:
                self.seen_at.append(t)
                self.latest[plan.robot_id] = (t, plan)
                for task in plan.tasks:
                    self.first_plan.setdefault(task.order_id, t)


@dataclass
class OpenWatch:
    """Open orders over time, from `fleet/status` (orders_by_state, not final)."""

    samples: list[tuple[float, int]] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def on_sample(self, s: Any) -> None:
        from schemas.fleet import FleetStatus
        from schemas.orders import OrderState

        try:
            fs = FleetStatus.from_bytes(s.payload.to_bytes())
        except Exception:  # noqa: BLE001 - a benchmark bystander: skip what it cannot read
            return
        n = sum(v for k, v in fs.orders_by_state.items()
                if k in OrderState.__members__.values() and not OrderState(k).final)
        with self.lock:
            self.samples.append((time.perf_counter(), n))

    def at(self, t: float) -> int:
        """Open orders in the last status before perf-counter time `t`."""
        with self.lock:
            i = bisect.bisect_right([x for x, _ in self.samples], t) - 1
            return self.samples[i][1] if i >= 0 else 0

    def peak(self) -> int:
        with self.lock:
            return max((n for _, n in self.samples), default=0)


def tree_rss_mib(pid: int) -> float:
    """Resident memory of a process and its live children (the planner worker), MiB."""
    total = 0
    pids = [pid] + [int(d) for d in os.listdir("/proc") if d.isdigit()
                    and (got := _proc_ticks(int(d))) is not None and got[1] == pid]
    for q in pids:
        try:
            for line in Path(f"/proc/{q}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    total += int(line.split()[1])
        except OSError:
            continue
    return total / 1024


@dataclass
class Procs:
    """Every process of a level, by role."""

    items: list[tuple[str, subprocess.Popen[bytes]]] = field(default_factory=list)

    def add(self, role: str, p: subprocess.Popen[bytes]) -> subprocess.Popen[bytes]:
        self.items.append((role, p))
        return p

    def ticks(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for role, p in self.items:
            out[role] = out.get(role, 0) + tree_ticks(p.pid)
        return out


def _wait(pred: Any, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise RuntimeError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(0.1)


def run_level(n: int, rates: Sequence[float], phase_s: float, roadmap: Any,
              rng: random.Random, backlog: int = 0) -> dict[str, Any]:
    """Start a fleet of `n` robots, load it, measure, tear it down; returns the level's row."""
    from tests.procs import endpoint, free_port, spawn, stop, wait_port

    tmp = Path(tempfile.mkdtemp(prefix=f"fleet-load-{n}-"))
    cfg = fleet_config(spread_starts(roadmap, n))
    cfg_path = tmp / "fleet.json"
    cfg_path.write_text(cfg.model_dump_json())
    ids = [r.robot_id for r in cfg.robots]
    real, simulated = ids[:min(REAL_AGENTS, n)], ids[min(REAL_AGENTS, n):]
    port = free_port()
    ep = endpoint(port)
    epoch = repr(time.time())
    clock = ["--epoch", epoch, "--speed", repr(SPEED)]
    mcap = tmp / "run.mcap"
    counts_path = tmp / "sim-counts.json"
    procs = Procs()
    stations = sorted(roadmap.stations)
    t_level = time.monotonic()
    print(f"[{n} robots] starting: {len(real)} agent processes, {len(simulated)} simulated "
          f"robots in one load generator ({tmp})", flush=True)
    try:
        procs.add("router", spawn(["router", "--listen", ep], tmp / "router.log"))
        wait_port(port)
        procs.add("dispatcher", spawn(["dispatcher", "--config", str(cfg_path), "--connect", ep,
                                       "--journal", str(tmp / "journal.db"), *clock],
                                      tmp / "dispatcher.log"))
        rec_log = tmp / "recorder.log"
        rec = procs.add("recorder", spawn(["record", "--out", str(mcap), "--connect", ep,
                                           "--config", str(cfg_path), *clock], rec_log))
        _wait(lambda: "recording antfleet/" in rec_log.read_text(errors="replace"), 30,
              "the recorder")
        for rid in real:
            procs.add("agent", spawn(["agent", "--id", rid, "--config", str(cfg_path),
                                      "--connect", ep, *clock], tmp / f"agent-{rid}.log"))
        sim = None
        if simulated:
            sim = procs.add("load generator", subprocess.Popen(
                [sys.executable, "-m", "benchmarks.fleet_load", "sim", str(cfg_path), ep, epoch,
                 str(counts_path), *simulated], stdout=open(tmp / "sim.log", "wb"),  # noqa: SIM115
                stderr=subprocess.STDOUT, cwd=Path(__file__).resolve().parent.parent))
        row = _measure(n, ep, ids, rates, phase_s, stations, rng, procs, tmp, backlog)
        if sim is not None:
            stop(sim, signal.SIGINT, timeout=20)
        time.sleep(1.0)  # the last states cross the router before the recorder stops
        stop(rec, signal.SIGINT, timeout=60)
    finally:
        for _, p in reversed(procs.items):
            stop(p)
    row.update(_loss(mcap, counts_path, simulated))
    row.update(planning_runs(tmp / "dispatcher.log"))
    row["level_s"] = time.monotonic() - t_level
    print(f"[{n} robots] done in {row['level_s']:.0f} s: reply p99 {row['reply_p99_ms']:.1f} ms, "
          f"({row['slow_replies']} over {TARGET_REPLY_P99_MS:g} ms, {row['slow_during_plans']} "
          f"while plans went out), accept->plan p99 {row['plan_p99_ms']:.0f} ms, replan p50 "
          f"{row['replan_p50_ms']:.0f} ms, states published {row['published']}, recorded "
          f"{row['recorded']} (lost {row['lost']})", flush=True)
    return row


def _submit_backlog(s: Any, n: int, count: int, stations: list[str], rng: random.Random
                    ) -> None:
    """`count` one-task orders of BACKLOG_SERVICE_S each, before the stream (not measured)."""
    t0 = time.monotonic()
    for i in range(count):
        o = Order(order_id=f"b{i}", tasks=[TaskSpec(
            task_id="t0", station=rng.choice(stations),
            window=TimeWindow(earliest=0, latest=3600), service_time=BACKLOG_SERVICE_S)])
        list(s.get(KEYS.orders_submit(), payload=o.to_bytes(), timeout=10.0))
        if (i + 1) % 200 == 0:
            print(f"[{n} robots]   backlog: {i + 1}/{count} submitted", flush=True)
    print(f"[{n} robots] backlog of {count} orders submitted in {time.monotonic() - t0:.0f} s",
          flush=True)


def _measure(n: int, ep: str, ids: list[str], rates: Sequence[float], phase_s: float,
             stations: list[str], rng: random.Random, procs: Procs,
             tmp: Path, backlog: int = 0) -> dict[str, Any]:
    watch = PlanWatch()
    worker = threading.Thread(target=watch.run, daemon=True)
    worker.start()
    opens = OpenWatch()
    dispatcher_pid = next(p.pid for role, p in procs.items if role == "dispatcher")
    rss: list[float] = []
    with open_session(SessionSettings(connect=(ep,))) as s:
        sub = s.declare_subscriber(KEYS.robot_plan("*"), watch.on_sample)
        osub = s.declare_subscriber(KEYS.fleet_status(), opens.on_sample)
        status_box: queue.SimpleQueue[bytes] = queue.SimpleQueue()
        ssub = s.declare_subscriber(KEYS.fleet_status(),
                                    lambda smp: status_box.put(smp.payload.to_bytes()))

        def alive() -> bool:
            from schemas.fleet import FleetStatus

            try:
                fs = FleetStatus.from_bytes(status_box.get(timeout=2.0))
            except queue.Empty:
                return False
            return sum(r.alive for r in fs.robots) == n

        _wait(alive, 90, f"the dispatcher to see {n} robots alive")
        ssub.undeclare()
        time.sleep(1.0)
        if backlog:
            _submit_backlog(s, n, backlog, stations, rng)
        print(f"[{n} robots] all alive; orders at {', '.join(f'{r:g}' for r in rates)}/s "
              f"for {phase_s:g} s each", flush=True)
        cpu0, t_cpu0 = procs.ticks(), time.monotonic()
        replies: list[float] = []
        spans: list[tuple[float, float]] = []
        accepted: dict[str, float] = {}
        per_rate = []
        k = 0
        for rate in rates:
            r0, a0 = len(replies), set(accepted)
            t_end = time.monotonic() + phase_s
            nxt = time.monotonic()
            while time.monotonic() < t_end:
                k += 1
                o = Order(order_id=f"o{k}", tasks=[TaskSpec(
                    task_id="t0", station=rng.choice(stations),
                    window=TimeWindow(earliest=0, latest=1800), service_time=2.0)])
                t0 = time.perf_counter()
                got = list(s.get(KEYS.orders_submit(), payload=o.to_bytes(), timeout=10.0))
                t1 = time.perf_counter()
                spans.append((t0, t1))
                if got and got[0].ok is not None:
                    accepted[o.order_id] = t1
                    replies.append(t1 - t0)
                nxt += 1.0 / rate
                if k % 20 == 0:
                    rss.append(tree_rss_mib(dispatcher_pid))
                time.sleep(max(0.0, nxt - time.monotonic()))
            time.sleep(0.5)
            with watch.lock:
                a2p = [watch.first_plan[o] - accepted[o] for o in set(accepted) - a0
                       if o in watch.first_plan]
            rr = [x * 1000 for x in replies[r0:]]
            per_rate.append({"robots": n, "rate_per_s": rate, "orders": len(rr),
                             "reply_p50_ms": pct(rr, 0.5), "reply_p99_ms": pct(rr, 0.99),
                             "plan_p50_ms": pct([x * 1000 for x in a2p], 0.5),
                             "plan_p99_ms": pct([x * 1000 for x in a2p], 0.99),
                             "unplanned": len(set(accepted) - a0) - len(a2p)})
            pr = per_rate[-1]
            print(f"[{n} robots]   {rate:g} orders/s: {pr['orders']} accepted, reply p99 "
                  f"{pr['reply_p99_ms']:.1f} ms, accept->plan p50/p99 {pr['plan_p50_ms']:.0f}/"
                  f"{pr['plan_p99_ms']:.0f} ms, {pr['unplanned']} not yet planned", flush=True)
        replans = _replans(s, watch, ids, rng)
        wall = time.monotonic() - t_cpu0
        cpu1 = procs.ticks()
        sub.undeclare()
        osub.undeclare()
    watch.inbox.put(None)
    worker.join(5)
    with watch.lock:
        a2p_all = [watch.first_plan[o] - t for o, t in accepted.items() if o in watch.first_plan]
        by_open = [(opens.at(t), 1000 * (watch.first_plan[o] - t))
                   for o, t in accepted.items() if o in watch.first_plan]
    cpu = {role: 100.0 * (cpu1.get(role, 0) - cpu0.get(role, 0)) / CLK_TCK / wall
           for role in cpu1}
    n_agents = sum(1 for role, _ in procs.items if role == "agent")
    if n_agents:
        cpu["agent (mean of each)"] = cpu.pop("agent") / n_agents
    # A slow reply that a plan publication overlaps waited behind the dispatcher's
    # handling of a planning result (its loop thread answers queries in arrival order).
    slow = [(a, b) for a, b in spans if b - a > TARGET_REPLY_P99_MS / 1000]
    with watch.lock:
        plan_times = sorted(watch.seen_at)
    behind_plan = sum(1 for a, b in slow
                      if bisect.bisect_left(plan_times, a) < bisect.bisect_right(plan_times, b))
    ms = [x * 1000 for x in replies]
    pms = [x * 1000 for x in a2p_all]
    rms = [x * 1000 for x in replans]
    # The target's condition: orders accepted while at least OPEN_TARGET[n] were open.
    loaded = [ms for open_n, ms in by_open if open_n >= OPEN_TARGET.get(n, math.inf)]
    return {"robots": n, "real_agents": n_agents, "simulated": n - n_agents,
            "backlog": backlog, "loaded_orders": len(loaded),
            "plan_p99_loaded_ms": pct(loaded, 0.99),
            "orders": len(accepted), "reply_p50_ms": pct(ms, 0.5), "reply_p99_ms": pct(ms, 0.99),
            "plan_p50_ms": pct(pms, 0.5), "plan_p99_ms": pct(pms, 0.99),
            "unplanned": len(accepted) - len(a2p_all),
            "slow_replies": len(slow), "slow_during_plans": behind_plan,
            "replan_n": len(rms), "replan_p50_ms": pct(rms, 0.5),
            "replan_max_ms": max(rms) if rms else float("nan"),
            "cpu_pct": cpu, "per_rate": per_rate, "tmp": str(tmp),
            "open_peak": opens.peak(), "by_open": by_open,
            "dispatcher_rss_mib": max(rss, default=float("nan")),
            "dispatcher_cpu_pct": cpu.get("dispatcher", float("nan"))}


def _replans(s: Any, watch: PlanWatch, ids: list[str], rng: random.Random) -> list[float]:
    """Put replan_requested for busy robots, one at a time; time until their next revision."""
    out: list[float] = []
    for _ in range(REPLAN_TRIALS):
        with watch.lock:
            busy = [(rid, p) for rid, (_, p) in watch.latest.items() if p.tasks]
        if not busy:
            break
        rid, plan = rng.choice(busy)
        ev = RobotEvent(stamp=max(plan.stamp, 0.0), robot_id=rid,
                        kind=EventKind.REPLAN_REQUESTED, plan_id=plan.plan_id,
                        revision=plan.revision, reason="fleet_load benchmark")
        t0 = time.perf_counter()
        s.put(KEYS.robot_events(rid), ev.to_bytes())
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            with watch.lock:
                t, p = watch.latest[rid]
            if p.revision > plan.revision:
                out.append(t - t0)
                break
            time.sleep(0.005)
        time.sleep(0.3)
    return out


def planning_runs(log: Path) -> dict[str, Any]:
    """Quick and full planning runs (request to result, wall ms) from the dispatcher's
    exit line `planning runs, request to result: quick n=.. p50=..ms p99=..ms max=..ms; ...`."""
    import re

    out: dict[str, Any] = {}
    text = log.read_text(errors="replace") if log.exists() else ""
    for kind in ("quick", "full"):
        m = re.search(kind + r" n=(\d+)(?: p50=(\d+)ms p99=(\d+)ms max=(\d+)ms)?", text)
        if m:
            out[f"{kind}_runs"] = int(m.group(1))
            if m.group(2):
                out[f"{kind}_p50_ms"] = float(m.group(2))
                out[f"{kind}_p99_ms"] = float(m.group(3))
    return out


def _loss(mcap: Path, counts_path: Path, simulated: list[str]) -> dict[str, Any]:
    """Simulated robots' states published (their own count) vs recorded in the MCAP."""
    from fleetlog.reader import RunReader

    if not simulated:
        return {"published": 0, "recorded": 0, "lost": 0, "state_hz": float("nan")}
    sim = json.loads(counts_path.read_text())
    published = sum(sim["counts"].values())
    with RunReader(mcap) as r:
        topics = r.info().topics
    recorded = sum(topics[KEYS.robot_state(rid)].count for rid in simulated
                   if KEYS.robot_state(rid) in topics)
    total = sum(t.count for t in topics.values())
    return {"published": published, "recorded": recorded, "lost": published - recorded,
            "recorded_total": total,
            "state_hz": published / len(simulated) / max(sim["seconds"], 1e-9)}


# --- planning time against tasks and robots (offline) ------------------------------------

def planning_curve(roadmap: Any, tasks: Sequence[int], robots: Sequence[int],
                   seed: int = 0) -> list[dict[str, Any]]:
    """`planner.api.plan` with the dispatcher's default ACO settings, n tasks x m robots.

    Leg searches are cached per source pose (planner.legs), so each size is planned
    twice: `cold_s` with robot poses never seen before (as after robots have moved; the
    station-to-station legs are warm from a first plan over every station) and `warm_s`
    the same problem again (robots standing still since the last replan).
    """
    from dispatcher.scheduler import warm_up
    from planner.api import plan
    from planner.problem import PlanningProblem, RobotStart, TaskRequest
    from planner.seq.stop import FirstOf, MaxIterations, MaxRuntime, NoImprovement
    from schemas.config import Kinematics

    warm_up(roadmap, Kinematics(), Footprint())
    stations = sorted(roadmap.stations)
    x0, y0 = spread_starts(roadmap, 1)[0]
    every = tuple(TaskRequest(f"w{j}", "w", st, 0.0, 1e6) for j, st in enumerate(stations))
    plan(PlanningProblem(roadmap, (RobotStart("w", x0, y0, 0.0),), every), MaxIterations(2))
    aco = AcoConfig()
    rng = random.Random(seed)
    rows = []
    for m in robots:
        nodes = spread_starts(roadmap, m)
        for n in tasks:
            rs = tuple(RobotStart(f"r{i}", x + rng.uniform(-0.1, 0.1), y + rng.uniform(-0.1, 0.1),
                                  rng.uniform(-math.pi, math.pi))
                       for i, (x, y) in enumerate(nodes))
            ts = tuple(TaskRequest(f"t{j}", f"o{j}", rng.choice(stations), 0.0, 3600.0, 2.0)
                       for j in range(n))
            problem = PlanningProblem(roadmap, rs, ts)
            runs = []
            for _ in range(2):
                stop = FirstOf(MaxRuntime(aco.time_limit_s), NoImprovement(aco.no_improvement))
                runs.append(plan(problem, stop, seed=seed, params=aco))
            cold, warm = runs
            rows.append({"tasks": n, "robots": m, "cold_s": cold.total_seconds,
                         "warm_s": warm.total_seconds, "solver_s": warm.seconds,
                         "iterations": warm.iterations, "served": warm.served})
            print(f"  plan {n:3d} tasks x {m:3d} robots: {cold.total_seconds:.3f} s with new "
                  f"robot poses, {warm.total_seconds:.3f} s again (solver {warm.seconds:.3f} s, "
                  f"{warm.iterations} iterations, {warm.served} served)", flush=True)
    return rows


def plot_curve(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for m in sorted({r["robots"] for r in rows}):
        mine = [r for r in rows if r["robots"] == m]
        line, = ax.plot([r["tasks"] for r in mine], [r["cold_s"] for r in mine], marker="o",
                        label=f"{m} robots")
        ax.plot([r["tasks"] for r in mine], [r["warm_s"] for r in mine], marker=".",
                linestyle=":", color=line.get_color())
    ax.set_xlabel("tasks")
    ax.set_ylabel("planning time, plan() end to end (s)")
    ax.set_title("planner.api.plan, paper map, ACO limit 0.5 s\n"
                 "solid: new robot poses; dotted: same problem again", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# --- report ------------------------------------------------------------------------------

def targets(levels: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Issue 17's targets, for the levels that ran (20 and 200 robots), and the
    recording target at 100 robots."""
    out: list[dict[str, Any]] = []

    def check(target: str, measured: str, ok: bool) -> None:
        out.append({"target": target, "measured": measured, "result": "PASS" if ok else "MISS"})

    by_n = {r["robots"]: r for r in levels}
    for n, reply_ms, plan_ms, open_n in ((20, 20.0, 100.0, 200), (200, 50.0, 250.0, 1000)):
        r = by_n.get(n)
        if r is None:
            continue
        check(f"reply p99 < {reply_ms:g} ms at {n} robots", f"{r['reply_p99_ms']:.1f} ms",
              r["reply_p99_ms"] < reply_ms)
        # Over the orders accepted with at least `open_n` open (none: the condition was
        # never reached, a MISS); the whole stream's p99 beside it.
        loaded = r.get("loaded_orders", 0)
        p99 = r.get("plan_p99_loaded_ms", float("nan"))
        check(f"accept -> first plan p99 < {plan_ms:g} ms at {n} robots with {open_n} "
              "open tasks", f"{p99:.0f} ms over {loaded} orders accepted with >= {open_n} "
              f"open (all: {r['plan_p99_ms']:.0f} ms; open peaked at {r['open_peak']}); "
              f"{r['unplanned']} never planned",
              loaded > 0 and p99 < plan_ms and r["unplanned"] == 0)
    r = by_n.get(200)
    if r is not None:
        check("dispatcher CPU below one core at 200 robots",
              f"{r['dispatcher_cpu_pct']:.0f} % of a core", r["dispatcher_cpu_pct"] < 100.0)
        check("no state lost at 200 robots x 10 Hz",
              f"{r['lost']} of {r['published']} lost, {r['state_hz']:.2f} Hz per robot",
              r["lost"] == 0 and r["state_hz"] >= 0.95 * STATE_HZ)
    r = by_n.get(RECORD_TARGET_ROBOTS)
    if r is not None:
        check(f"{RECORD_TARGET_ROBOTS} robots at {STATE_HZ:g} Hz recorded, no loss",
              f"{r['lost']} of {r['published']} lost, {r['state_hz']:.2f} Hz per robot",
              r["lost"] == 0 and r["state_hz"] >= 0.95 * STATE_HZ)
    return out


def plot_open(levels: list[dict[str, Any]], path: Path) -> None:
    """Accept -> first plan latency against the open orders at acceptance, per level."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for lv in levels:
        pts = sorted(lv.get("by_open", []))
        if not pts:
            continue
        edges = np.linspace(0, max(o for o, _ in pts) + 1, 11)
        mids, p50, p99 = [], [], []
        for lo, hi in zip(edges, edges[1:], strict=False):
            xs = [ms for o, ms in pts if lo <= o < hi]
            if xs:
                mids.append((lo + hi) / 2)
                p50.append(pct(xs, 0.5))
                p99.append(pct(xs, 0.99))
        line, = ax.plot(mids, p50, marker="o", label=f"{lv['robots']} robots, p50")
        ax.plot(mids, p99, marker=".", linestyle=":", color=line.get_color(),
                label=f"{lv['robots']} robots, p99")
    ax.set_xlabel("open orders at acceptance")
    ax.set_ylabel("accept -> first plan (ms)")
    ax.set_yscale("log")
    ax.set_title("accept -> first plan carrying the order, sustained stream", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def markdown(levels: list[dict[str, Any]], per_rate: list[dict[str, Any]],
             cpu_rows: list[dict[str, Any]], plan_rows: list[dict[str, Any]],
             checks: list[dict[str, Any]]) -> str:
    def table(rows: list[dict[str, Any]], cols: list[str]) -> str:
        def fmt(v: Any) -> str:
            return f"{v:.4g}" if isinstance(v, float) else str(v)
        lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        lines += ["| " + " | ".join(fmt(r.get(c, "")) for c in cols) + " |" for r in rows]
        return "\n".join(lines)

    return "\n\n".join([
        "# fleet_load", "Shared 2-core machine; wall-clock figures are noisy. Real agent "
        f"processes: up to {REAL_AGENTS} per level; the other robots are simulated by one "
        "load-generator process (plan-following by waypoint interpolation, RobotState at "
        f"{STATE_HZ:g} Hz each, a liveliness token each). `slow_replies`: intake replies over "
        f"{TARGET_REPLY_P99_MS:g} ms; `slow_during_plans`: those during which plans were "
        "published (the reply waited behind the dispatcher's handling of a planning result).",
        "## Targets", table(checks, ["target", "measured", "result"]),
        "## Levels", table(levels, LEVEL_COLS),
        "## Order rates", table(per_rate, RATE_COLS),
        "## CPU per process (% of one core)", table(cpu_rows, list(cpu_rows[0]) if cpu_rows
                                                    else []),
        "## Planning time against tasks and robots (planner.api.plan, offline)",
        table(plan_rows, PLAN_COLS), "![planning time](fleet_load_planning.png)",
        "## Accept -> first plan against open orders",
        "![latency against open orders](fleet_load_open.png)"])


LEVEL_COLS = ["robots", "real_agents", "simulated", "backlog", "orders", "open_peak",
              "reply_p50_ms", "reply_p99_ms", "plan_p50_ms", "plan_p99_ms", "loaded_orders",
              "plan_p99_loaded_ms", "unplanned", "slow_replies",
              "slow_during_plans", "replan_n", "replan_p50_ms", "replan_max_ms", "quick_runs",
              "quick_p50_ms", "quick_p99_ms", "full_runs", "full_p50_ms", "full_p99_ms",
              "dispatcher_cpu_pct", "dispatcher_rss_mib", "published", "recorded", "lost",
              "state_hz"]
RATE_COLS = ["robots", "rate_per_s", "orders", "reply_p50_ms", "reply_p99_ms", "plan_p50_ms",
             "plan_p99_ms", "unplanned"]
PLAN_COLS = ["tasks", "robots", "cold_s", "warm_s", "solver_s", "iterations", "served"]


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["sim"]:
        return sim_main(argv[1:])
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="20 and 100 robots, short phases")
    ap.add_argument("--sustained", action="store_true",
                    help="issue 17's stream: 20, 100 and 200 robots, 4 orders/s for 300 s")
    ap.add_argument("--levels", default=None, help="robot counts, e.g. 10,20,50,100")
    ap.add_argument("--rates", default=None, help="orders per second, e.g. 0.5,1,2,4")
    ap.add_argument("--phase", type=float, default=None, help="seconds per order rate")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--backlog", type=int, default=None,
                    help="orders submitted before the stream at every level (default: "
                         "--sustained's BACKLOG)")
    args = ap.parse_args(argv)
    levels_n = [int(x) for x in args.levels.split(",")] if args.levels else (
        [20, 100, 200] if args.sustained else [20, 100] if args.quick else [10, 20, 50, 100])
    rates = [float(x) for x in args.rates.split(",")] if args.rates else (
        [4.0] if args.sustained else [1.0, 4.0] if args.quick else [0.5, 1.0, 2.0, 4.0])
    phase = args.phase or (300.0 if args.sustained else 6.0 if args.quick else 12.0)
    short = args.quick or args.sustained  # the stream's own runs are the measure there
    tasks_axis = [5, 20, 40] if short else [5, 10, 20, 40, 80]
    robots_axis = [1, 10, 20] if short else [1, 5, 10, 20, 50, 100]
    t0 = time.monotonic()
    rng = random.Random(args.seed)
    roadmap = paper_roadmap()

    print("planning time against tasks and robots (offline):", flush=True)
    plan_rows = planning_curve(roadmap, tasks_axis, robots_axis, args.seed)
    def backlog(n: int) -> int:
        if args.backlog is not None:
            return args.backlog
        return BACKLOG.get(n, 0) if args.sustained else 0

    levels = [run_level(n, rates, phase, roadmap, rng, backlog(n)) for n in levels_n]

    per_rate = [r for lv in levels for r in lv["per_rate"]]
    cpu_rows = [{"robots": lv["robots"], **{k: round(v, 1) for k, v in lv["cpu_pct"].items()}}
                for lv in levels]
    checks = targets(levels)
    print("\nlevels:")
    print_table(levels, LEVEL_COLS)
    print("\norder rates:")
    print_table(per_rate, RATE_COLS)
    print("\nCPU per process (% of one core over the measured window):")
    cols = ["robots"] + sorted({k for r in cpu_rows for k in r if k != "robots"})
    print_table(cpu_rows, cols)
    print("\nplanning time (planner.api.plan, paper map, default ACO: 0.5 s limit, "
          "200 iterations without improvement):")
    print_table(plan_rows, PLAN_COLS)
    print("\ntargets:")
    print_table(checks, ["target", "measured", "result"])
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    png = OUT_DIR / "fleet_load_planning.png"
    plot_curve(plan_rows, png)
    plot_open(levels, OUT_DIR / "fleet_load_open.png")
    md = OUT_DIR / "fleet_load.md"
    md.write_text(markdown([{k: v for k, v in lv.items() if k in LEVEL_COLS} for lv in levels],
                           per_rate, [{c: r.get(c, "") for c in cols} for r in cpu_rows],
                           plan_rows, checks) + "\n")
    out = write_json("fleet_load", {
        "config": {"levels": levels_n, "rates": rates, "phase_s": phase, "speed": SPEED,
                   "state_hz": STATE_HZ, "real_agents_max": REAL_AGENTS, "quick": args.quick,
                   "aco": {"time_limit_s": 0.1, "no_improvement": 50}, "planning_tick_s": 0.1},
        "levels": [{k: v for k, v in lv.items() if k != "by_open"} for lv in levels],
        "latency_by_open_orders": {lv["robots"]: lv["by_open"] for lv in levels},
        "planning": plan_rows, "targets": checks,
        "seconds": time.monotonic() - t0,
        "note": "shared 2-core machine; wall-clock figures; robots beyond the real agents "
                "are simulated by one load-generator process"})
    print(f"\nwrote {out}, {md}, {png} in {time.monotonic() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
