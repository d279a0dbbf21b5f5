"""One leadership term: the ordinary `DispatcherService`, fenced by the lease and the epoch.

The service is the one `antfleet dispatcher` runs with SQLite; only what it is given
differs. Its journal writes go to etcd fenced by the epoch (`Deposed` when another
leads), its bus publishes only while the lease is surely held (`LeaderBus`), and what
it closes at the end of the term (planner, journal) stays open for the next one: a
deposed leader becomes a standby with its planner worker still warm.

A term ends when the process is asked to stop, when etcd refuses a write (`Deposed`)
or cannot be reached for one, and when the lease is no longer surely held
(`Lease.valid()`): a watcher thread ends the service's loop within one tick, and the
bus drops every publication from that moment on.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from dispatcher.bus import Bus, LivelinessHandler, QueryHandler, SampleHandler
from dispatcher.core import Event
from dispatcher.etcd_client import EtcdError
from dispatcher.etcd_journal import Deposed, EtcdJournal
from dispatcher.journal import JournalError, JournalOp
from dispatcher.leader import Lease
from dispatcher.scheduler import PlanningRequest
from dispatcher.service import DispatcherService, PlannerRunner
from schemas.robot import Plan

WATCH_S = 0.02  # how often the term's watcher reads the lease's local validity


class LeaderBus:
    """A `Bus` that publishes only while `lease.valid()`: a leader that stalled past its
    lease (a SIGSTOP, say) sends nothing when it wakes up, not even what it was sending."""

    def __init__(self, bus: Bus, lease: Lease) -> None:
        self._bus = bus
        self._lease = lease
        self.dropped = 0

    def serve(self, key: str, handler: QueryHandler) -> None:
        self._bus.serve(key, handler)

    def subscribe(self, key: str, handler: SampleHandler) -> None:
        self._bus.subscribe(key, handler)

    def watch_liveliness(self, key: str, handler: LivelinessHandler) -> None:
        self._bus.watch_liveliness(key, handler)

    def declare_token(self, key: str) -> None:
        self._bus.declare_token(key)

    def publish(self, key: str, payload: bytes) -> None:
        if self._lease.valid():
            self._bus.publish(key, payload)
        else:
            self.dropped += 1

    def publish_cached(self, key: str, payload: bytes) -> None:
        if self._lease.valid():
            self._bus.publish_cached(key, payload)
        else:
            self.dropped += 1

    def connected(self) -> bool:
        return self._bus.connected()

    def close(self) -> None:
        self._bus.close()


class TermJournal:
    """The etcd journal as one term's service holds it: closing it ends nothing."""

    def __init__(self, journal: EtcdJournal) -> None:
        self._j = journal

    def write(self, ops: list[JournalOp] | tuple[JournalOp, ...]) -> int:
        return self._j.write(ops)

    def lookup(self, order_id: str) -> Any:
        return self._j.lookup(order_id)

    def add(self, order: Any) -> None:
        self._j.add(order)

    def close(self) -> None:
        pass  # the process closes the journal; a deposed leader goes on reading it


class KeepPlanner:
    """The planner as one term's service holds it: closing it keeps the worker warm."""

    def __init__(self, planner: PlannerRunner) -> None:
        self._p = planner

    def submit(self, request: PlanningRequest, done: Callable[[Event], None]) -> None:
        self._p.submit(request, done)

    def hurry(self) -> None:
        self._p.hurry()

    def published(self, plan: Plan, payload: bytes) -> None:
        self._p.published(plan, payload)

    def close(self) -> None:
        self._p.hurry()  # a run under way returns soon; its result goes to a closed inbox


@dataclass
class TermEnd:
    """Why a term ended: `stopped` (asked to), else what deposed it."""

    stopped: bool
    reason: str


def run_term(service: DispatcherService, lease: Lease, stop: threading.Event) -> TermEnd:
    """Serve until `stop`, the lease is no longer surely held, or etcd refuses a write."""
    over = threading.Event()

    def watch() -> None:
        while not over.is_set() and not stop.is_set() and lease.valid():
            over.wait(WATCH_S)
        over.set()

    threading.Thread(target=watch, name="term-watch", daemon=True).start()
    try:
        service.run(over)
    except Deposed as exc:
        return TermEnd(False, str(exc))
    except (EtcdError, JournalError) as exc:
        return TermEnd(False, f"a journal write failed: {exc}")
    finally:
        over.set()
    if stop.is_set():
        return TermEnd(True, "asked to stop")
    return TermEnd(False, "the lease was lost" if lease.lost.is_set()
                   else f"the lease was not renewed in time ({-lease.remaining():.1f} s over)")


__all__ = ["KeepPlanner", "LeaderBus", "TermEnd", "TermJournal", "run_term"]
