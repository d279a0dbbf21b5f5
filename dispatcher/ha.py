"""`antfleet dispatcher --journal etcd://...`: the fleet's leader, or its hot standby.

One process goes through terms. As a **standby** it has everything a leader needs
but the leadership: the map and roadmap, a warm planner worker, a Zenoh session, a
core built ahead (its travel table is the slow part), a lease kept alive, and the
journal's replica, which it keeps current by reading the log every FOLLOW_S in the same
request that reads the leader key. When the key is gone (its holder's lease expired,
or it resigned) it campaigns; the winner reads the log once more (nothing can be
written after the key went) and **takes over**: the replica goes into the core under
the new epoch, the ordinary service declares everything and republishes every
robot's plan (stamped with the new epoch) and every order's status. Robots drive
their cached plans meanwhile; the restored core replans them once they report.

Deposed (etcd refused a write, the lease lapsed), a leader undeclares what it served
and, with `--standby`, becomes a standby again; without it, it exits 1. Without
`--standby` a dispatcher also refuses to start while another leads. Stopped, a leader
resigns (revokes its lease) so a standby takes over at once.
"""

from __future__ import annotations

import secrets
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any

from dispatcher.core import DispatcherCore
from dispatcher.errors import DispatcherError
from dispatcher.etcd_client import EtcdClient, EtcdError, EtcdUnavailable, Kv, parse_etcd_url
from dispatcher.etcd_journal import Deposed, EtcdJournal, Fence, JournalKeys, fleet_root
from dispatcher.etcd_security import PLAIN, EtcdConfigError, EtcdSecurity
from dispatcher.ha_term import KeepPlanner, LeaderBus, TermEnd, TermJournal, run_term
from dispatcher.journal import JournalError, SaveMeta, Snapshot
from dispatcher.leader import Lease, campaign, candidate_name, holder_of, renewal_summary
from dispatcher.service import (
    DispatcherOptions,
    DispatcherService,
    ProcessPlanner,
    robot_parks,
    robot_starts,
    run_summary,
)
from planner.roadmap import Roadmap
from schemas.fleet import FleetClock
from schemas.keys import FleetKeys

FOLLOW_S = 0.1  # a standby reads the log and the leader key this often (one request)
REPORT_S = 30.0  # a standby says it is still following this often


class LeaderConflict(DispatcherError):
    """Another dispatcher leads this fleet and this one was not started with --standby."""


class LostLeadership(DispatcherError):
    """This dispatcher lost the leadership and was not started with --standby."""


@dataclass
class Node:
    """What one dispatcher process keeps across its terms."""

    opts: DispatcherOptions
    standby: bool
    roadmap: Roadmap
    map_payload: bytes
    journal: EtcdJournal
    lease: Lease
    planner: ProcessPlanner
    jkeys: JournalKeys
    fingerprint: dict[str, str]
    name: str = ""

    @property
    def fleet(self) -> str:
        return self.opts.config.fleet


def _log(msg: str) -> None:
    print(f"antfleet dispatcher: {msg}", flush=True)


def run_ha_dispatcher(opts: DispatcherOptions, standby: bool, stop: threading.Event,
                      security: EtcdSecurity = PLAIN) -> int:
    """Lead or stand by for the fleet until `stop`; 0, or LostLeadership/LeaderConflict.
    `security`: TLS and an etcd user (`dispatcher.etcd_security`), for an etcds:// journal."""
    from fleetbus import open_session

    node = _prepare(opts, standby, stop, security)
    try:
        with open_session(opts.settings) as session:
            while not stop.is_set():
                core = _follow(node, stop)
                if core is None:
                    break
                end = _lead(node, session, core, stop)
                if end is not None:
                    if not standby:
                        raise LostLeadership(f"deposed: {end}; start it again, or with "
                                             "--standby to wait as the fleet's hot standby")
                    _log(f"deposed: {end}; standing by again")
    finally:
        node.planner.close()
        node.lease.close()
        _log(f"lease {renewal_summary(node.lease)}; journal {node.journal.stats}")
        node.journal.close()
    print("antfleet dispatcher stopped", file=sys.stderr, flush=True)
    return 0


def _prepare(opts: DispatcherOptions, standby: bool, stop: threading.Event,
             security: EtcdSecurity) -> Node:
    """Map, roadmap, the journal (its fleet checked), a lease and a warm planner."""
    from dispatcher.fingerprint import differences, fingerprint, from_meta
    from planner.jit import COMPILE_NOTE, cache_is_warm
    from planner.mapmsg import to_map_message
    from planner.maps import load_map
    from planner.roadmap import build_roadmap

    cfg = opts.config
    target = parse_etcd_url(str(opts.journal))
    if target.tls != security.tls:
        raise EtcdConfigError(f"{target.url()}: the TLS settings given do not match the "
                              "journal's scheme (etcds:// is TLS, etcd:// plain HTTP)")
    grid = load_map(cfg.map, opts.base_dir)
    widest = max((r.footprint for r in cfg.robots), key=lambda f: f.bounding_radius)
    roadmap = build_roadmap(grid, widest, cfg.roadmap)
    map_payload = to_map_message(grid, roadmap, stamp=0.0).to_bytes()
    journal = EtcdJournal(EtcdClient(target.endpoints, security=security),
                          fleet_root(target.prefix, cfg.fleet))
    fp = fingerprint(cfg, map_payload)
    diff = differences(from_meta(journal.state.meta), fp)
    if diff:
        journal.close()
        raise JournalError(f"{target.url()} was written for another fleet: its "
                           f"{', '.join(diff)} differ from this config's")
    lease = Lease(lambda: EtcdClient(target.endpoints, security=security))
    if not cache_is_warm():
        _log(COMPILE_NOTE)
    try:
        planner = ProcessPlanner(roadmap, cfg.robots[0].kinematics, widest,
                                 progress=lambda s: _log(f"planner still warming up ({s:.0f} s)"),
                                 stop=stop)
    except BaseException:
        lease.close()
        journal.close()
        raise
    return Node(opts, standby, roadmap, map_payload, journal, lease, planner,
                journal.keys, fp, candidate_name(secrets.token_hex(4)))


def _clock(node: Node, now_if_unknown: bool) -> FleetClock | None:
    """The fleet clock: --epoch/--speed, else the journal's; None while unknown."""
    meta = node.journal.state.meta
    epoch = node.opts.epoch or (float(meta["epoch"]) if "epoch" in meta else None)
    if epoch is None and now_if_unknown:
        epoch = time.time()
    if epoch is None:
        return None
    speed = node.opts.speed or (float(meta["speed"]) if "speed" in meta else None)
    return FleetClock(epoch=epoch, speed=speed or node.opts.config.speed)


def _new_core(node: Node, clock: FleetClock) -> DispatcherCore:
    """A core with nothing handled yet, restored at takeover (`DispatcherCore.restore`)."""
    cfg = node.opts.config
    return DispatcherCore(cfg, clock, node.roadmap, robot_starts(cfg, node.roadmap), None,
                          seed=node.opts.seed, incarnation=secrets.token_hex(4),
                          archive=node.journal, parks=robot_parks(cfg, node.roadmap))


def _follow(node: Node, stop: threading.Event) -> DispatcherCore | None:
    """Stand by until elected: the core to lead with (restored later), or None if stopped."""
    core: DispatcherCore | None = None
    seen = Seen()
    while not stop.is_set():
        if core is None and (clock := _clock(node, now_if_unknown=False)) is not None:
            core = _new_core(node, clock)
        try:
            _, got = node.journal.catch_up(also=[node.jkeys.leader])
            kv = got[node.jkeys.leader]
            epoch = _campaign(node) if kv is None else _ours(node, kv)
            if epoch is not None:
                node.journal.catch_up()  # nothing can be written after the key went
        except EtcdUnavailable as exc:
            _log(f"standby: etcd unreachable ({exc}); retrying")
            stop.wait(1.0)
            continue
        if epoch is not None:
            clock = _clock(node, now_if_unknown=True)
            assert clock is not None
            node.journal.fence = Fence(node.jkeys.leader, epoch)
            return core or _new_core(node, clock)
        if kv is not None:
            seen.note(node, kv)
        stop.wait(FOLLOW_S)
    return None


@dataclass
class Seen:
    """The leader a standby last reported, and when."""

    key: tuple[bytes, int] | None = None
    said: float = 0.0

    def note(self, node: Node, kv: Kv) -> None:
        if self.key != (kv.value, kv.create_revision):
            self.key, self.said = (kv.value, kv.create_revision), time.monotonic()
            holder = holder_of(kv.value, kv.create_revision)
            if not node.standby:
                raise LeaderConflict(
                    f"fleet {node.fleet!r} is led by {holder.name} (epoch {holder.epoch}): "
                    "add --standby to run this one as its hot standby")
            _log(f"standby for fleet {node.fleet!r}: leader {holder.name} at epoch "
                 f"{holder.epoch}; journal at batch {node.journal.seq}")
        elif time.monotonic() - self.said > REPORT_S:
            self.said = time.monotonic()
            _log(f"standby: following the journal, batch {node.journal.seq}")


def _ours(node: Node, kv: Kv) -> int | None:
    """The epoch, when the key is this process's own on its live lease (it won, then lost
    the answer, or the read after winning failed): it leads."""
    if kv.lease == node.lease.id and node.lease.valid() \
            and holder_of(kv.value, kv.create_revision).name == node.name:
        return kv.create_revision
    return None


def _campaign(node: Node) -> int | None:
    if not node.lease.valid():
        node.lease.grant()
    return campaign(node.journal.client, node.jkeys.leader, node.lease, node.name)


def _lead(node: Node, session: Any, core: DispatcherCore, stop: threading.Event) -> str | None:
    """One term as leader; None when stopped, else why it ended."""
    from dispatcher.bus import ZenohBus

    t0 = time.monotonic()
    assert node.journal.fence is not None
    epoch = node.journal.fence.epoch
    snap = node.journal.state.load()
    fresh = not snap.orders and snap.epoch is None
    core.restore(snap, epoch)
    cfg = node.opts.config
    bus = LeaderBus(ZenohBus(session), node.lease)
    # TermJournal is a Journal to the service: write, lookup, add and close.
    journal: Any = TermJournal(node.journal)
    service = DispatcherService(bus, core, FleetKeys(cfg.fleet), core.clock, journal,
                                KeepPlanner(node.planner), node.map_payload,
                                cfg.dispatcher.planning_tick_s)
    try:
        end = _serve(node, service, snap, fresh, epoch, t0, stop)
    finally:
        service.close()
        bus.close()
        _log(f"term of epoch {epoch}: loop time per event: {service.stats.summary()}; "
             f"publications dropped outside the lease: {bus.dropped}; planning runs: "
             f"{run_summary(core.run_wall)}")
    _record_end(node, epoch, end)
    node.journal.fence = None
    node.lease.stop(revoke=True)  # resign: a standby takes over without waiting for the TTL
    node.journal.resync()
    return None if end.stopped else end.reason


def _record_end(node: Node, epoch: int, end: TermEnd) -> None:
    """Note in the journal, fenced, why the term ended. A leader whose lease lapsed on its
    own clock (a stall) may still hold the key: then the note lands and it resigns; one
    that was deposed meanwhile learns it from etcd's refusal."""
    why = "stopped" if end.stopped else end.reason
    try:
        node.journal.write([SaveMeta("term_end", f"{node.name} at epoch {epoch}: {why}"[:500])])
    except Deposed as exc:
        _log(f"deposed: {exc}")
    except (EtcdError, JournalError) as exc:
        _log(f"the end of the term could not be noted: {exc}")


def _serve(node: Node, service: DispatcherService, snap: Snapshot, fresh: bool, epoch: int,
           t0: float, stop: threading.Event) -> TermEnd:
    """Start the service (a fenced write or two) and run the term."""
    from dispatcher.fingerprint import as_meta, from_meta

    cfg = node.opts.config
    try:
        if from_meta(snap.meta) != node.fingerprint:
            node.journal.write([SaveMeta(k, v) for k, v in as_meta(node.fingerprint).items()])
        service.start(fresh)
    except (Deposed, EtcdError, JournalError) as exc:
        return TermEnd(False, f"at takeover: {exc}")
    clock = service.core.clock
    _log(f"fleet {cfg.fleet!r}, {len(cfg.robots)} robots, leader {node.name} at epoch "
         f"{epoch}, {len(snap.orders)} orders resumed, journal at batch {node.journal.seq}, "
         f"took over in {1e3 * (time.monotonic() - t0):.0f} ms (restore, declare, "
         f"republish), epoch {clock.epoch:.3f}, speed x{clock.speed:g}")
    return run_term(service, node.lease, stop)


__all__ = ["FOLLOW_S", "LeaderConflict", "LostLeadership", "run_ha_dispatcher"]
