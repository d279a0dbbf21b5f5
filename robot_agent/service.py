"""The agent's thin Zenoh shell: session, token, subscriptions, the tick loop.

Zenoh callbacks only put payloads on a queue; the loop drains it, ticks the
pure `AgentCore` and publishes. State goes out every `1/agent.state_rate_hz`
fleet seconds (10 Hz fleet time), but never faster than a wall cap: each
agent's share of FLEET_WALL_HZ states a second for the whole fleet, and at
least MAX_WALL_HZ. With 4 robots the cap is 100 Hz, so the demo at x10 keeps
10 Hz of fleet time; 20 robots at x10 get 50 Hz (a state every 0.2 fleet s).
The cap keeps the agents from swamping two shared cores (4 agents at 200 Hz,
the demo at x20 uncapped, took half a core more and under load starved the
dispatcher: 10 of 30 orders on time); positions stay exact at any period
because the kinematics are analytic in time, and conflict prediction samples
every 0.1 fleet s anyway.
"""

from __future__ import annotations

import math
import os
import queue
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fleetbus import open_session
from robot_agent.core import AgentCore
from robot_agent.errors import AgentError, StartPoseError
from robot_agent.faults import Faults
from schemas.common import MAX_TEXT
from schemas.config import FleetConfig
from schemas.errors import SchemaError
from schemas.fleet import FleetClock, FleetStatus
from schemas.keys import FleetKeys, parse_key
from schemas.robot import PauseReply, PauseRequest, Pose2D, RobotEvent
from schemas.transport import FUTURE_STAMP_WALL_S, LEASE_MS, SessionSettings

MAX_WALL_HZ = 50.0  # per agent, whatever the fleet size
FLEET_WALL_HZ = 400.0  # shared by a small fleet's agents
CRASH_EXIT = 3
CRASH_FLUSH_S = 0.05  # let the fault event leave before the hard exit


@dataclass(frozen=True)
class AgentOptions:
    """Everything `antfleet agent` resolved from its arguments."""

    robot_id: str
    config: FleetConfig
    settings: SessionSettings
    start: Pose2D
    faults: Faults = Faults()
    epoch: float | None = None
    speed: float | None = None


def wall_period(state_rate_hz: float, speed: float, fleet_size: int) -> float:
    """Wall seconds between ticks: the fleet-time state period, capped at the larger of
    MAX_WALL_HZ and this agent's share of FLEET_WALL_HZ."""
    cap = max(MAX_WALL_HZ, FLEET_WALL_HZ / max(fleet_size, 1))
    return max(1.0 / (state_rate_hz * speed), 1.0 / cap)


def resolve_start(config: FleetConfig, robot_id: str, start: str | None,
                  base_dir: Path | None = None) -> Pose2D:
    """The start pose: `--start X,Y[,THETA]`, else the config's pose or station."""
    if start is not None:
        parts = start.split(",")
        try:
            nums = [float(p) for p in parts]
        except ValueError:
            raise StartPoseError(f"--start {start!r}: expected X,Y[,THETA] numbers") from None
        if len(nums) not in (2, 3) or not all(math.isfinite(v) for v in nums):
            raise StartPoseError(f"--start {start!r}: expected 2 or 3 finite numbers X,Y[,THETA]")
        return Pose2D(x=nums[0], y=nums[1], theta=nums[2] if len(nums) == 3 else 0.0)
    where = config.robot(robot_id).start
    if isinstance(where, Pose2D):
        return where
    from planner.errors import PlannerError
    from planner.maps import load_map
    from planner.roadmap import build_roadmap

    try:
        grid = load_map(config.map, base_dir)
        roadmap = build_roadmap(grid, config.robot(robot_id).footprint, config.roadmap)
        x, y = roadmap.station_xy(where)
    except PlannerError as exc:
        raise StartPoseError(f"robot {robot_id!r} start station {where!r}: {exc}") from None
    return Pose2D(x=x, y=y, theta=0.0)


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _describe(ev: RobotEvent) -> str:
    extra = " ".join(f"{k}={v}" for k, v in (("task", ev.task_id), ("plan", ev.plan_id),
                                              ("rev", ev.revision), ("reason", ev.reason))
                     if v is not None)
    return f"t={ev.stamp:.2f} {ev.kind.value} {extra}".rstrip()


def run_agent(opts: AgentOptions, stop: threading.Event) -> int:
    """Run one robot until `stop` is set (exit 0) or an injected crash (os._exit)."""
    import zenoh
    import zenoh.ext

    rid = opts.robot_id
    keys = FleetKeys(opts.config.fleet)
    inbox: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
    pauses: queue.SimpleQueue[Any] = queue.SimpleQueue()  # zenoh.Query, answered by the loop

    def handler(kind: str, skip_own: bool = False):  # type: ignore[no-untyped-def]
        def on_sample(sample: zenoh.Sample) -> None:
            parsed = parse_key(str(sample.key_expr))
            entity = parsed.entity if parsed is not None else None
            if skip_own and entity == rid:
                return
            # Identity comes from the key: it travels with the payload to the core.
            inbox.put((f"{kind}:{entity or ''}", sample.payload.to_bytes()))
        return on_sample

    with open_session(opts.settings) as session:
        entities: list[object] = []
        try:
            entities.append(session.liveliness().declare_token(keys.robot_alive(rid)))
            status_sub = None
            if opts.epoch is None:
                status_sub = session.declare_subscriber(keys.fleet_status(),
                                                        handler("status"))
                entities.append(status_sub)
            entities.append(zenoh.ext.declare_advanced_subscriber(
                session, keys.robot_plan(rid), handler("plan"),
                history=zenoh.ext.HistoryConfig(detect_late_publishers=True),
                recovery=zenoh.ext.RecoveryConfig(periodic_queries=None, heartbeat=True)))
            entities.append(zenoh.ext.declare_advanced_subscriber(
                session, keys.robot_plan("*"), handler("peer_plan", skip_own=True),
                history=zenoh.ext.HistoryConfig(detect_late_publishers=True)))
            entities.append(session.declare_subscriber(keys.robot_state("*"),
                                                       handler("peer_state", skip_own=True)))

            def on_alive(sample: zenoh.Sample) -> None:
                parsed = parse_key(str(sample.key_expr))
                if (sample.kind == zenoh.SampleKind.DELETE and parsed is not None
                        and parsed.entity and parsed.entity != rid):
                    inbox.put(("peer_lost", parsed.entity.encode()))

            entities.append(session.liveliness().declare_subscriber(
                keys.robot_alive("*"), on_alive))
            # Its own key only: who may ask is the router ACL's business (operators and
            # the dispatcher); the query is answered from the loop, after the core has it.
            entities.append(session.declare_queryable(keys.robot_pause(rid), pauses.put))
            state_pub = session.declare_publisher(keys.robot_state(rid))
            event_pub = session.declare_publisher(
                keys.robot_events(rid), congestion_control=zenoh.CongestionControl.BLOCK)
            entities += [state_pub, event_pub]

            clock = _clock(opts, inbox, stop)
            if clock is None:
                return 0
            period = wall_period(opts.config.agent.state_rate_hz, clock.speed,
                                 len(opts.config.robots))
            core = AgentCore(opts.config, rid, opts.start, clock.now(), opts.faults,
                             state_period=period * clock.speed,
                             max_gap=LEASE_MS / 1000.0 * clock.speed,
                             future_stamp=FUTURE_STAMP_WALL_S * clock.speed)
            _log(f"antfleet agent {rid}: fleet {opts.config.fleet!r} at "
                 f"({opts.start.x:g}, {opts.start.y:g}), speed x{clock.speed:g}, "
                 f"state every {period * clock.speed:.3g} fleet s, incarnation "
                 f"{core.completions.incarnation}")

            def publish(events: list[RobotEvent]) -> None:
                for ev in events:
                    # The log first: it is the robot's own record of what it did, and a
                    # process killed the moment its event is heard has written it by then.
                    _log(f"agent {rid}: {_describe(ev)}")
                    event_pub.put(ev.to_bytes())

            next_wall = time.monotonic()
            while not stop.is_set():
                while True:
                    try:
                        kind, payload = inbox.get_nowait()
                    except queue.Empty:
                        break
                    kind, _, sender = kind.partition(":")
                    if kind == "plan":
                        dropped = core.follower.old_epoch
                        publish(core.on_own_plan(payload))
                        if core.follower.old_epoch != dropped:
                            _log(f"agent {rid}: {core.follower.dropped}")
                    elif kind == "peer_state":
                        core.on_peer_state(payload, sender or None)
                    elif kind == "peer_plan":
                        core.on_peer_plan(payload, sender or None)
                    elif kind == "peer_lost":
                        core.on_peer_lost(payload.decode())
                while True:
                    try:
                        answer_pause(core, pauses.get_nowait(), clock.now())
                    except queue.Empty:
                        break
                out = core.tick(clock.now())
                publish(out.events)
                if out.crash:
                    time.sleep(CRASH_FLUSH_S)
                    os._exit(CRASH_EXIT)  # a hard crash: no undeclare, the token just vanishes
                if out.state is not None:
                    state_pub.put(out.state.to_bytes())
                next_wall += period
                delay = next_wall - time.monotonic()
                if delay < 0:
                    next_wall = time.monotonic()  # overrun: do not try to catch up in a burst
                stop.wait(max(delay, 0.0))
        finally:
            for ent in reversed(entities):
                undeclare = getattr(ent, "undeclare", None)
                if undeclare is not None:
                    undeclare()
    _log(f"antfleet agent {rid}: stopped")
    return 0


def answer_pause(core: AgentCore, query: Any, now: float) -> None:
    """Apply one `robots/<id>/pause` query to the core and answer it; a bad payload gets
    an error reply naming the problem, and the agent goes on."""
    rid = core.robot_id
    raw = query.payload
    try:
        try:
            req = PauseRequest.from_bytes(raw.to_bytes() if raw is not None else b"")
        except SchemaError as exc:
            query.reply_err(f"robot {rid!r}: bad pause request: {exc}"[:MAX_TEXT].encode())
            return
        if core.set_paused(req.paused):
            _log(f"agent {rid}: t={now:.2f} {'paused' if req.paused else 'resumed'} "
                 "by an operator")
        reply = PauseReply(robot_id=rid, stamp=max(now, 0.0), paused=core.paused)
        query.reply(query.key_expr, reply.to_bytes())
    except Exception as exc:  # noqa: BLE001 - zenoh.ZError (the querier gone): not fatal
        _log(f"agent {rid}: could not answer a pause query: {str(exc)[:200]}")
    finally:
        query.drop()


def _clock(opts: AgentOptions, inbox: queue.SimpleQueue[tuple[str, bytes]],
           stop: threading.Event) -> FleetClock | None:
    """The fleet clock from --epoch/--speed, else from the first fleet/status (None if stopped)."""
    if opts.epoch is not None:
        return FleetClock(epoch=opts.epoch, speed=opts.speed or opts.config.speed)
    _log(f"antfleet agent {opts.robot_id}: no --epoch, waiting for fleet/status")
    held: list[tuple[str, bytes]] = []
    clock: FleetClock | None = None
    while clock is None and not stop.is_set():
        try:
            kind, payload = inbox.get(timeout=0.1)
        except queue.Empty:
            continue
        if kind.partition(":")[0] != "status":
            held.append((kind, payload))
            continue
        try:
            status = FleetStatus.from_bytes(payload)
        except SchemaError as exc:
            _log(f"antfleet agent {opts.robot_id}: ignoring bad fleet/status: {exc}")
            continue
        clock = status.clock
        if opts.speed is not None:
            clock = FleetClock(epoch=clock.epoch, speed=opts.speed)
    for item in held:
        inbox.put(item)
    return clock


__all__ = ["AgentError", "AgentOptions", "FLEET_WALL_HZ", "MAX_WALL_HZ", "answer_pause",
           "resolve_start", "run_agent", "wall_period"]
