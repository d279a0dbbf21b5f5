"""The dispatcher's thin shell: bus callbacks enqueue, one loop thread runs the core.

Bus callbacks (queryables, subscribers, liveliness) only put raw inputs on a
queue. The loop thread stamps them with fleet time, hands them to
`DispatcherCore.handle` and carries out the commands: journal writes are
committed before the replies and publications that follow them, queries are
answered from the loop thread (zenoh-python allows replying from any thread
while the query object is kept), plans go out through cached publishers so a
late-joining agent gets its current plan. The ACO runs in a worker process
(`ProcessPlanner`) so intake replies never wait for it.
"""

from __future__ import annotations

import dataclasses
import itertools
import queue
import secrets
import sys
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from dispatcher.bus import Bus, IncomingQuery
from dispatcher.collector import Collector
from dispatcher.core import (
    CancelRequested,
    Command,
    DispatcherCore,
    Event,
    HurryPlanning,
    Notice,
    OrderSubmitted,
    Persist,
    PlanFailed,
    PlanReady,
    PublishFleetStatus,
    PublishPlan,
    PublishStatus,
    Reply,
    RobotAppeared,
    RobotEventReceived,
    RobotLost,
    RobotStateReceived,
    StartPlanning,
    StatusQueried,
    Tick,
)
from dispatcher.errors import DispatcherError
from dispatcher.journal import Journal, Snapshot
from dispatcher.plancache import PackedRequest, PlanSender, PlanStore, slim
from dispatcher.scheduler import PlanningRequest, solve, warm_up
from planner.errors import PlannerError, RoadmapError
from planner.problem import RoadmapLike
from planner.roadmap import Roadmap
from planner.seq.stop import StopFlag
from schemas.config import FleetConfig
from schemas.fleet import FleetClock
from schemas.keys import FleetKeys, client_of, parse_key
from schemas.orders import OrderRejected, RejectCode
from schemas.robot import Plan, Pose2D
from schemas.transport import SessionSettings


class PlannerRunner(Protocol):
    def submit(self, request: PlanningRequest, done: Callable[[Event], None]) -> None: ...

    def hurry(self) -> None:
        """Make the running run return its best so far (no-op when none runs)."""
        ...

    def published(self, plan: Plan, payload: bytes) -> None:
        """`plan` went out as `payload` (its wire JSON), for a worker to be sent as it is."""
        ...

    def close(self) -> None: ...


class InlinePlanner:
    """Plans synchronously on the loop thread (unit tests: deterministic order)."""

    def __init__(self, roadmap: RoadmapLike) -> None:
        self.roadmap = roadmap

    def submit(self, request: PlanningRequest, done: Callable[[Event], None]) -> None:
        done(_run_plan(request, self.roadmap))

    def hurry(self) -> None:
        pass  # runs are synchronous: nothing is ever under way here

    def published(self, plan: Plan, payload: bytes) -> None:
        pass  # requests are never encoded here

    def close(self) -> None:
        pass


class PlannerStartError(DispatcherError):
    """The planning worker did not come up (stopped, or never warm)."""


class ProcessPlanner:
    """Plans in a worker process, so the ACO never holds the loop thread's GIL.

    The planner's compiled kernels keep the GIL while they run (tens of
    milliseconds at a time), which delayed intake replies on a planner thread;
    a process keeps intake replies in the low milliseconds. The roadmap goes to
    the worker once, at start, and the worker warms the planner up there. Each
    request carries only the plans the worker does not hold yet (`plancache`).
    """

    def __init__(self, roadmap: RoadmapLike, kinematics: Any, footprint: Any,
                 progress: Callable[[float], None] | None = None,
                 stop: threading.Event | None = None) -> None:
        import multiprocessing

        # spawn, not fork: the parent holds zenoh and sqlite threads and handles.
        self._ctx = multiprocessing.get_context("spawn")
        # One run at a time (one worker, and the core waits for each result), so one
        # flag shared with the worker is enough: cleared at submit, set by hurry(). Shared
        # memory, not an Event: the worker's compiled local search reads it too (StopFlag).
        self._hurry = self._ctx.RawArray("B", 1)
        self._args = (roadmap, kinematics, footprint, self._hurry)
        self.restarts = 0
        self.warm_up_s = self._start(progress, stop)

    def _start(self, progress: Callable[[float], None] | None,
               stop: threading.Event | None) -> float:
        """A fresh worker, warmed up; returns the warm-up's seconds."""
        from concurrent.futures import ProcessPoolExecutor
        from concurrent.futures import TimeoutError as FutureTimeout

        self._pool = ProcessPoolExecutor(max_workers=1, mp_context=self._ctx,
                                         initializer=_worker_init, initargs=self._args)
        self._sender = PlanSender()  # a fresh worker holds no plans
        ready = self._pool.submit(_worker_ready)
        t0 = reported = time.monotonic()
        while True:
            try:
                return float(ready.result(timeout=0.5))
            except FutureTimeout:
                now = time.monotonic()
                if now - t0 > WARM_UP_LIMIT_S or (stop is not None and stop.is_set()):
                    self._pool.shutdown(wait=False, cancel_futures=True)
                    raise PlannerStartError(
                        "stopped while the planner was warming up" if stop and stop.is_set()
                        else f"planner not warm after {WARM_UP_LIMIT_S:g} s") from None
                if progress is not None and now - reported >= WARM_UP_REPORT_S:
                    reported = now
                    progress(now - t0)

    def hurry(self) -> None:
        self._hurry[0] = 1

    def published(self, plan: Plan, payload: bytes) -> None:
        self._sender.published(plan, payload)

    def submit(self, request: PlanningRequest, done: Callable[[Event], None]) -> None:
        from concurrent.futures.process import BrokenProcessPool

        self._hurry[0] = 0
        try:
            fut = self._pool.submit(_worker_plan, self._sender.pack(request))
        except BrokenProcessPool:
            # The worker died (killed for memory, say): a new one, and this run on it.
            _log("planning worker died: starting a new one")
            self._pool.shutdown(wait=False, cancel_futures=True)
            self.restarts += 1
            self._start(None, None)
            fut = self._pool.submit(_worker_plan, self._sender.pack(request))

        def finished(f: Any) -> None:
            exc = f.exception()
            if exc is not None:
                # Whatever failed, the worker may not hold this request's plans: the next
                # request carries them all (the core retries on the next tick).
                self._sender.forget()
                _log(f"planning failed: {exc!r}")
                done(PlanFailed(request.now, repr(exc)))
            else:
                done(f.result())

        fut.add_done_callback(finished)

    def close(self) -> None:
        self._hurry[0] = 1  # a run under way returns its best at once: shutdown waits for it
        self._pool.shutdown(wait=True, cancel_futures=True)


_WORKER: dict[str, Any] = {}
WARM_UP_REPORT_S = 10.0  # a line in the log this often while the planner compiles
WARM_UP_LIMIT_S = 900.0  # a cold compile takes about 90 s; a loaded machine, a few


def _worker_init(roadmap: RoadmapLike, kinematics: Any, footprint: Any, hurry: Any) -> None:
    import os
    import signal

    # The parent handles SIGINT/SIGTERM and shuts the pool down itself.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = os.getppid()

    def watch_parent() -> None:
        # A SIGKILLed dispatcher cannot shut its pool down: do not outlive it.
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(0)

    threading.Thread(target=watch_parent, name="parent-watch", daemon=True).start()
    _WORKER["roadmap"] = roadmap
    import numpy as np

    _WORKER["hurry"] = StopFlag(np.frombuffer(hurry, dtype=np.uint8))
    _WORKER["plans"] = PlanStore()
    try:
        _WORKER["warm"] = warm_up(roadmap, kinematics, footprint)
    except Exception:  # noqa: BLE001 - logged; each plan then fails visibly as PlanFailed
        _log(f"planner warm-up failed:\n{traceback.format_exc()}")
        _WORKER["warm"] = float("nan")


def _worker_ready() -> float:
    return float(_WORKER["warm"])


def _worker_plan(packed: PackedRequest) -> Event:
    request = _WORKER["plans"].unpack(packed)
    ev = _run_plan(request, _WORKER["roadmap"], _WORKER["hurry"])
    return PlanReady(ev.now, slim(ev.outcome)) if isinstance(ev, PlanReady) else ev


def _run_plan(request: PlanningRequest, roadmap: RoadmapLike,
              hurry: StopFlag | None = None) -> Event:
    try:
        return PlanReady(request.now, solve(request, roadmap, hurry))
    except PlannerError as exc:
        _log(f"planning failed: {exc}")
        return PlanFailed(request.now, str(exc))


def _log(msg: str) -> None:
    print(f"dispatcher: {msg}", file=sys.stderr, flush=True)


QUERIES_KEPT = 10_000  # inbox waits of recent queries kept for the exit log


@dataclass
class ServiceStats:
    events: int = 0
    replies: int = 0
    plans: int = 0
    internal_errors: int = 0
    handle_s: dict[str, tuple[int, float, float]] = field(default_factory=dict)
    """Per event kind: (count, total seconds, slowest seconds) spent in the loop."""
    query_wait_s: deque[float] = field(default_factory=lambda: deque(maxlen=QUERIES_KEPT))
    """Wall seconds each recent query waited in the inbox before the loop took it up: the
    dispatcher's share of a reply's latency besides its handling (`handle_s`)."""

    def timed(self, kind: str, seconds: float) -> None:
        n, total, worst = self.handle_s.get(kind, (0, 0.0, 0.0))
        self.handle_s[kind] = (n + 1, total + seconds, max(worst, seconds))

    def waits(self) -> str:
        """`n=.. p50=..ms p99=..ms max=..ms` of the queries' inbox waits."""
        xs = sorted(self.query_wait_s)
        if not xs:
            return "n=0"
        p50, p99 = (1e3 * xs[min(len(xs) - 1, round(f * (len(xs) - 1)))] for f in (0.5, 0.99))
        return f"n={len(xs)} p50={p50:.1f}ms p99={p99:.1f}ms max={1e3 * xs[-1]:.1f}ms"

    def summary(self) -> str:
        return ", ".join(f"{k} n={n} mean={1e3 * t / n:.2f}ms max={1e3 * w:.1f}ms"
                         for k, (n, t, w) in sorted(self.handle_s.items()))


def run_summary(runs: Mapping[bool, Sequence[float]]) -> str:
    """`quick n=.. p50=..ms p99=..ms max=..ms; full ...` of planning runs' wall seconds."""
    parts = []
    for quick in (True, False):
        xs = sorted(runs.get(quick, ()))
        name = "quick" if quick else "full"
        if not xs:
            parts.append(f"{name} n=0")
            continue
        p50, p99 = (1e3 * xs[min(len(xs) - 1, round(f * (len(xs) - 1)))] for f in (0.5, 0.99))
        parts.append(f"{name} n={len(xs)} p50={p50:.0f}ms p99={p99:.0f}ms "
                     f"max={1e3 * xs[-1]:.0f}ms")
    return "; ".join(parts)


QUERY, RESULT, INPUT = 0, 1, 2  # the inbox's ranks, first out first


class Inbox:
    """The loop's inputs by rank: queries (submit, cancel, status), then planning results,
    then the rest (states, events, liveliness) in arrival order.

    At 200 robots the loop takes 2,000 states a second; a query queued behind a burst
    of them (after a long planning result, say) waited for all of them (reply p99 84 ms
    in benchmarks/fleet_load.py). Nothing a query does depends on the states queued
    before it being handled first. A planning result goes before queued states too: its
    plans are what new orders wait for, and it is rebased on the latest state handled,
    tens of ms old at most, which the lead point of a moving robot's plan covers.
    Within a rank, arrival order.

    States (`put_state`) are kept latest per key: a state that a newer one of the same
    robot overtakes while both wait is dropped unread, and the newer one is handled
    at its own place in the order. Every state is the robot's whole report, and the
    fields the core must not miss are repeated in each until acted on: completions
    until the dispatcher acknowledges them (`done`, the last 32), the refused plan
    (`rejected_*`); the rest (pose, mode, waypoint reached) the newest supersedes.
    Decoding states was 37 % of the loop at 200 robots (py-spy), and a burst queued
    behind a planning result was decoded only to be overwritten. The one report lost
    is that of an agent process that died while a state of its successor (a new
    `incarnation`) came in behind its last one unhandled: a restart takes seconds, the
    inbox is milliseconds behind."""

    def __init__(self) -> None:
        self._q: queue.PriorityQueue[tuple[int, int, tuple[str, Any]]] = queue.PriorityQueue()
        self._seq = itertools.count()
        self._lock = threading.Lock()
        self._latest: dict[str, tuple[int, bytes]] = {}  # state key -> (seq, payload)
        self.superseded = 0
        """States dropped unread because a newer one of the same robot came in."""

    def put(self, item: tuple[str, Any], rank: int = INPUT) -> None:
        self._q.put((rank, next(self._seq), item))

    def put_state(self, key: str, payload: bytes) -> None:
        """A robot state on `key`; it replaces one of that key still waiting."""
        with self._lock:  # seq and slot together: the slot always holds the newest seq
            seq = next(self._seq)
            self._latest[key] = (seq, payload)
        self._q.put((INPUT, seq, ("state", key)))

    def get(self, timeout: float) -> tuple[str, Any]:
        item = self._live(*self._q.get(timeout=timeout))
        # A superseded state's newer marker is queued behind it (same rank, later seq),
        # so this does not wait again; only when two callback threads raced on one key
        # may nothing be left: queue.Empty then, as after a timeout.
        return item if item is not None else self.get_nowait()

    def get_nowait(self) -> tuple[str, Any]:
        while True:
            item = self._live(*self._q.get_nowait())
            if item is not None:
                return item

    def _live(self, rank: int, seq: int, item: tuple[str, Any]) -> tuple[str, Any] | None:
        """The item as the loop handles it; None for a state that a newer one replaced."""
        kind, data = item
        if kind != "state" or not isinstance(data, str):
            return item
        with self._lock:
            slot = self._latest.get(data)
            if slot is None or slot[0] != seq:
                self.superseded += 1
                return None
            del self._latest[data]
        return "state", (data, slot[1])


class DispatcherService:
    """Wires a `DispatcherCore` to a `Bus`; `run` until stopped, or `pump` from tests."""

    def __init__(self, bus: Bus, core: DispatcherCore, keys: FleetKeys, clock: FleetClock,
                 journal: Journal | None, planner: PlannerRunner,
                 map_payload: bytes | None = None, tick_s: float = 0.2) -> None:
        self.bus = bus
        self.core = core
        self.keys = keys
        self.clock = clock
        self.journal = journal
        self.planner = planner
        self.map_payload = map_payload
        self.tick_s = tick_s
        self.stats = ServiceStats()
        self.inbox = Inbox()
        self._queries: dict[int, IncomingQuery] = {}
        self._qid = 0
        self._qlock = threading.Lock()
        self._next_tick = 0.0
        self._link_up = True
        self.collector = Collector()  # started by the process (`run_dispatcher`), not tests

    # --- set-up ----------------------------------------------------------------------------

    def start(self, fresh: bool) -> None:
        """Declare everything on the bus; `fresh` when the journal was empty."""
        if self.journal is not None and fresh:
            self.journal.write(self.core.initial_ops())
        k = self.keys
        # `orders/submit/<client>`, and the bare key for the default client. With the
        # secure deployment's ACL each client can reach only its own key.
        for client in (None, "*"):
            self.bus.serve(k.orders_submit(client), lambda q: self._enqueue_query("submit", q))
            self.bus.serve(k.orders_cancel(client), lambda q: self._enqueue_query("cancel", q))
        self.bus.serve(k.order_status("*"), lambda q: self._enqueue_query("status", q))
        if self.map_payload is not None:
            payload = self.map_payload
            self.bus.serve(k.map(), lambda q: q.reply_ok(payload))  # immutable: no loop needed
        self.bus.subscribe(k.robot_state("*"), self.inbox.put_state)
        self.bus.subscribe(k.robot_events("*"),
                           lambda key, p: self.inbox.put(("event", (key, p))))
        self.bus.watch_liveliness(k.robot_alive("*"),
                                  lambda key, alive: self.inbox.put(("alive", (key, alive))))
        self.bus.declare_token(k.dispatcher_alive())
        if self.map_payload is not None:
            self.bus.publish(k.map(), self.map_payload)
        for plan in self.core.current_plans():
            self.bus.publish_cached(k.robot_plan(plan.robot_id), plan.to_bytes())
        self._republish()
        self._next_tick = time.monotonic()

    def _republish(self) -> None:
        """Put every order's status again: a client or recorder that (re)joined sees it."""
        for st in self.core.statuses(self.clock.now()):
            self.bus.publish(self.keys.order_status(st.order_id), st.to_bytes())

    def _enqueue_query(self, kind: str, q: IncomingQuery) -> None:
        with self._qlock:
            self._qid += 1
            qid = self._qid
            self._queries[qid] = q
        data = q.key if kind == "status" else (q.payload, client_of(q.key))
        self.inbox.put((kind, (qid, data, time.monotonic())), QUERY)

    # --- loop ------------------------------------------------------------------------------

    def run(self, stop: threading.Event) -> None:
        while not stop.is_set():
            self.pump(max(0.0, self._next_tick - time.monotonic()))

    def pump(self, timeout: float = 0.0) -> int:
        """Handle queued inputs (waiting up to `timeout` for the first), then a due tick."""
        n = 0
        try:
            item = self.inbox.get(timeout=timeout) if timeout > 0 else self.inbox.get_nowait()
            while True:
                self._dispatch(item)
                n += 1
                item = self.inbox.get_nowait()
        except queue.Empty:
            pass
        if time.monotonic() >= self._next_tick:
            self._next_tick = time.monotonic() + self.tick_s
            self.tick_now()
            self.collector.maybe()
        due = self.core.next_due()
        if due is not None:
            # A suspect robot's bound ends before the next tick: tick then, not up to a
            # tick period (2 fleet s at x10) late.
            at = time.monotonic() + max(0.0, due - self.clock.now()) / self.clock.speed
            self._next_tick = min(self._next_tick, at)
        return n

    def tick_now(self) -> None:
        """Run a tick now; on a link that came back, republish every order's status."""
        up = self.bus.connected()
        if up and not self._link_up:
            self._republish()
        self._link_up = up
        self._handle(Tick(self.clock.now(), link_up=up))

    def _dispatch(self, item: tuple[str, Any]) -> None:
        kind, data = item
        now = self.clock.now()
        ev: Event | None = None
        if kind in ("submit", "cancel", "status"):
            self.stats.query_wait_s.append(time.monotonic() - data[2])
        if kind == "submit":
            qid, (payload, client), _ = data
            ev = OrderSubmitted(now, qid, payload, client)
        elif kind == "cancel":
            qid, (payload, client), _ = data
            ev = CancelRequested(now, qid, payload, client)
        elif kind == "status":
            qid, key, _ = data
            parsed = parse_key(key)
            oid = parsed.entity if parsed is not None and parsed.kind == "order_status" else None
            oid = None if oid is None or "*" in oid or "$" in oid else oid
            ev = StatusQueried(now, qid, oid)
        elif kind in ("state", "event"):
            key, payload = data
            parsed = parse_key(key)
            if parsed is None or parsed.entity is None:
                return
            cls = RobotStateReceived if kind == "state" else RobotEventReceived
            ev = cls(now, parsed.entity, payload)
        elif kind == "alive":
            key, alive = data
            parsed = parse_key(key)
            if parsed is None or parsed.kind != "robot_alive" or parsed.entity is None:
                return
            ev = RobotAppeared(now, parsed.entity) if alive else RobotLost(
                now, parsed.entity, link_up=self.bus.connected())
        elif kind == "planned":
            # The worker stamps its result with the request's time; the core needs the
            # time it arrives (plans are trimmed to where robots are now, statuses
            # stamped now, the planning latency measured, the next run asked for now).
            ev = dataclasses.replace(data, now=now)
            if isinstance(ev, PlanReady) and ev.outcome.unresolved:
                _log("reservations left unresolved: " + "; ".join(
                    f"{u.robot_id} vs {u.other} at t={u.t:.1f} ({u.x:.2f}, {u.y:.2f}): {u.reason}"
                    for u in ev.outcome.unresolved[:4]))
        if ev is not None:
            self._handle(ev)

    def _handle(self, ev: Event) -> None:
        self.stats.events += 1
        t0 = time.perf_counter()
        try:
            self._handle_inner(ev)
        finally:
            self.stats.timed(type(ev).__name__, time.perf_counter() - t0)

    def _handle_inner(self, ev: Event) -> None:
        try:
            cmds = self.core.handle(ev)
        except Exception:  # noqa: BLE001 - logged with its traceback; the service must go on
            self.stats.internal_errors += 1
            _log(f"internal error handling {type(ev).__name__}:\n{traceback.format_exc()}")
            if isinstance(ev, (OrderSubmitted, CancelRequested)):
                self._reply(ev.query, False, OrderRejected(
                    code=RejectCode.INTERNAL, message="internal error; see dispatcher log",
                    stamp=min(max(ev.now, 0.0), 1e9)).to_bytes())
            return
        self.execute(cmds)

    def execute(self, cmds: list[Command]) -> None:
        k = self.keys
        for c in cmds:
            if isinstance(c, Persist):
                if self.journal is not None:
                    self.journal.write(c.ops)
            elif isinstance(c, Reply):
                self._reply(c.query, c.ok, c.payload)
            elif isinstance(c, PublishStatus):
                self.bus.publish(k.order_status(c.status.order_id), c.status.to_bytes())
            elif isinstance(c, PublishPlan):
                payload = c.plan.to_bytes()
                self.bus.publish_cached(k.robot_plan(c.plan.robot_id), payload)
                self.planner.published(c.plan, payload)
                self.stats.plans += 1
            elif isinstance(c, PublishFleetStatus):
                self.bus.publish(k.fleet_status(), c.status.to_bytes())
            elif isinstance(c, StartPlanning):
                self.planner.submit(c.request,
                                    lambda ev: self.inbox.put(("planned", ev), RESULT))
            elif isinstance(c, HurryPlanning):
                self.planner.hurry()
            elif isinstance(c, Notice):
                _log(c.text)

    def _reply(self, qid: int, ok: bool, payload: bytes) -> None:
        with self._qlock:
            q = self._queries.pop(qid, None)
        if q is None:
            return
        if ok:
            q.reply_ok(payload)
        else:
            q.reply_err(payload)
        self.stats.replies += 1

    def close(self) -> None:
        """Answer what is still queued as refused, stop the planner, close the journal."""
        with self._qlock:
            left = list(self._queries.items())
            self._queries.clear()
        for _, q in left:
            q.reply_err(OrderRejected(code=RejectCode.INTERNAL,
                                      message="dispatcher shutting down").to_bytes())
        self.planner.close()
        if self.journal is not None:
            self.journal.close()


__all__ = ["DispatcherConflict", "DispatcherOptions", "DispatcherService", "InlinePlanner",
           "PlannerRunner", "ProcessPlanner", "ServiceStats", "check_alone", "open_journal",
           "robot_parks", "robot_starts", "run_dispatcher"]


# --- the process ---------------------------------------------------------------------------

@dataclass(frozen=True)
class DispatcherOptions:
    config: FleetConfig
    settings: SessionSettings
    journal: str | None = None
    epoch: float | None = None
    speed: float | None = None
    base_dir: Path | None = None  # the config file's folder, for relative map paths
    seed: int = 0


def robot_starts(config: FleetConfig, roadmap: Roadmap) -> dict[str, Pose2D]:
    """Each robot's configured start pose (a station name becomes its node, heading 0)."""
    return {r.robot_id: _place(roadmap, r.start, f"robots.{i}.start")
            for i, r in enumerate(config.robots)}


def robot_parks(config: FleetConfig, roadmap: Roadmap) -> dict[str, Pose2D]:
    """Where each robot waits with nothing to do: its `park`, else its start."""
    return {r.robot_id: _place(roadmap, r.park if r.park is not None else r.start,
                               f"robots.{i}.{'start' if r.park is None else 'park'}")
            for i, r in enumerate(config.robots)}


def _place(roadmap: Roadmap, where: Pose2D | str, field: str) -> Pose2D:
    if isinstance(where, Pose2D):
        return where
    try:
        x, y = roadmap.station_xy(where)
    except RoadmapError as exc:
        raise RoadmapError(f"{field}: {exc}") from None
    return Pose2D(x=x, y=y, theta=0.0)


def run_dispatcher(opts: DispatcherOptions, stop: threading.Event) -> int:
    """Load the map, resume the journal, serve the bus until `stop` is set."""
    from dispatcher.bus import ZenohBus
    from fleetbus import open_session
    from planner.jit import COMPILE_NOTE, cache_is_warm
    from planner.mapmsg import to_map_message
    from planner.maps import load_map
    from planner.roadmap import build_roadmap

    cfg = opts.config
    grid = load_map(cfg.map, opts.base_dir)
    widest = max((r.footprint for r in cfg.robots), key=lambda f: f.bounding_radius)
    roadmap = build_roadmap(grid, widest, cfg.roadmap)
    map_payload = to_map_message(grid, roadmap, stamp=0.0).to_bytes()
    journal, snapshot, fresh = open_journal(opts, map_payload)
    journal_speed = snapshot.meta.get("speed") if snapshot is not None else None
    epoch = opts.epoch or (snapshot.epoch if snapshot is not None else None) or time.time()
    speed = opts.speed or (float(journal_speed) if journal_speed else None) or cfg.speed
    clock = FleetClock(epoch=epoch, speed=speed)
    incarnation = secrets.token_hex(4)
    core = DispatcherCore(cfg, clock, roadmap, robot_starts(cfg, roadmap), snapshot,
                          seed=opts.seed, incarnation=incarnation, archive=journal,
                          parks=robot_parks(cfg, roadmap))
    keys = FleetKeys(cfg.fleet)
    if not cache_is_warm():
        print(f"antfleet dispatcher: {COMPILE_NOTE}", flush=True)
    planner = ProcessPlanner(roadmap, cfg.robots[0].kinematics, widest, progress=lambda s: print(
        f"antfleet dispatcher: planner still warming up ({s:.0f} s)", flush=True), stop=stop)
    with open_session(opts.settings) as session:
        check_alone(session, keys, opts.settings)
        bus = ZenohBus(session)
        service = DispatcherService(bus, core, keys, clock, journal, planner,
                                    map_payload, cfg.dispatcher.planning_tick_s)
        try:
            # Startup objects (map, roadmap, tables) never die: out of the cyclic
            # collector's scans; and full collections on the loop's schedule, not CPython's.
            service.collector.start()
            service.start(fresh)
            resumed = len(snapshot.orders) if snapshot is not None else 0
            print(f"antfleet dispatcher: fleet {cfg.fleet!r}, {len(cfg.robots)} robots, "
                  f"map {grid.width_m:g} x {grid.height_m:g} m, {roadmap.node_count} nodes, "
                  f"epoch {epoch:.3f}, speed x{speed:g}, {resumed} orders resumed, "
                  f"planner warm-up {planner.warm_up_s:.2f} s, incarnation {incarnation}",
                  flush=True)
            service.run(stop)
        finally:
            service.collector.stop()
            service.close()
            bus.close()
            _log(f"loop time per event: {service.stats.summary()}")
            _log(f"queries' wait in the inbox: {service.stats.waits()}; states superseded "
                 f"unread: {service.inbox.superseded}")
            _log("core: " + ", ".join(f"{k}={v}" for k, v in sorted(service.core.stats.items())))
            _log("planning runs, request to result: " + run_summary(service.core.run_wall))
            _log(f"full garbage collections: {service.collector.runs}, longest "
                 f"{1e3 * service.collector.longest_s:.0f} ms")
    print("antfleet dispatcher stopped", file=sys.stderr, flush=True)
    return 0


class DispatcherConflict(DispatcherError):
    """Another dispatcher of this fleet is alive on the bus."""


ALONE_QUERY_S = 1.5  # the router answers a liveliness query from what it holds: fast


def check_alone(session: Any, keys: FleetKeys, settings: SessionSettings) -> None:
    """Refuse to serve a fleet whose dispatcher token is alive: two would fight over robots."""
    replies = session.liveliness().get(keys.dispatcher_alive(), timeout=ALONE_QUERY_S)
    if any(r.ok is not None for r in replies):
        where = ", ".join(settings.connect) or "the configured router"
        raise DispatcherConflict(
            f"another dispatcher of fleet {keys.fleet!r} is alive behind {where}: stop it "
            "first (two dispatchers would send the robots conflicting plans)")


def open_journal(opts: DispatcherOptions, map_payload: bytes
                 ) -> tuple[Journal | None, Snapshot | None, bool]:
    """The journal (locked), what it holds, and whether it is fresh.

    A journal written for another fleet config or map is refused, naming what differs;
    a fresh one (or one from before fingerprints) gets this fleet's fingerprint."""
    from dispatcher.fingerprint import as_meta, differences, fingerprint, from_meta
    from dispatcher.journal import JournalError, SaveMeta

    if not opts.journal:
        _log("antfleet dispatcher: WARNING: no --journal: accepted orders and plans live in "
             "memory only, and a restart loses every one of them")
        return None, None, True
    journal = Journal(opts.journal)
    try:
        snapshot = journal.load()
        fp = fingerprint(opts.config, map_payload)
        stored = from_meta(snapshot.meta)
        diff = differences(stored, fp)
        if diff:
            raise JournalError(
                f"{opts.journal} was written for another fleet: its {', '.join(diff)} "
                "differ from this config's; use a new --journal, or the config and map it was "
                "written with")
        if stored != fp:
            journal.write([SaveMeta(k, v) for k, v in as_meta(fp).items()])
    except BaseException:
        journal.close()
        raise
    fresh = not snapshot.orders and snapshot.epoch is None
    return journal, snapshot, fresh
