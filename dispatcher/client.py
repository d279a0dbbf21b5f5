"""FleetClient: submit, cancel, status and watch over Zenoh, as users and the CLI do.

Replies come from the dispatcher's `orders/submit` and `orders/cancel`
queryables; order progress is followed on `orders/<id>/status`.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Iterator
from types import TracebackType
from typing import Any

from schemas.errors import SchemaError
from schemas.fleet import FleetStatus, MapMessage
from schemas.keys import FleetKeys
from schemas.orders import (
    CancelAccepted,
    CancelRequest,
    Order,
    OrderAccepted,
    OrderRejected,
    OrderStatus,
)
from schemas.transport import SessionSettings, open_session


class ClientError(Exception):
    """Base of the client's errors."""


class NoDispatcher(ClientError):
    """No dispatcher answered in time."""


class Refused(ClientError):
    """The dispatcher refused the request; `rejection` holds its reply."""

    def __init__(self, rejection: OrderRejected) -> None:
        who = f"order {rejection.order_id!r}" if rejection.order_id else "request"
        super().__init__(f"{who} refused ({rejection.code}): {rejection.message}")
        self.rejection = rejection


class FleetClient:
    """A client session on one fleet's bus."""

    def __init__(self, settings: SessionSettings, fleet: str = "default",
                 timeout: float = 5.0) -> None:
        self.keys = FleetKeys(fleet)
        self.timeout = timeout
        self._session: Any = open_session(settings)

    def __enter__(self) -> FleetClient:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        self._session.close()

    def _query(self, key: str, payload: bytes) -> tuple[bool, bytes]:
        deadline = time.monotonic() + self.timeout
        # The router may not yet know the dispatcher's queryable right after start.
        while True:
            for reply in self._session.get(key, payload=payload, timeout=self.timeout):
                if reply.ok is not None:
                    return True, reply.ok.payload.to_bytes()
                return False, reply.err.payload.to_bytes()
            if time.monotonic() >= deadline:
                raise NoDispatcher(f"no dispatcher answered on {key} within {self.timeout:g} s")
            time.sleep(0.1)

    def submit_raw(self, payload: bytes) -> OrderAccepted:
        """Send raw bytes to `orders/submit` (for tests of bad input)."""
        ok, data = self._query(self.keys.orders_submit(), payload)
        if ok:
            return OrderAccepted.from_bytes(data)
        raise Refused(_rejection(data))

    def submit(self, order: Order) -> OrderAccepted:
        """Submit an order; returns the acceptance or raises Refused."""
        return self.submit_raw(order.to_bytes())

    def cancel(self, order_id: str) -> CancelAccepted:
        ok, data = self._query(self.keys.orders_cancel(),
                               CancelRequest(order_id=order_id).to_bytes())
        if ok:
            return CancelAccepted.from_bytes(data)
        raise Refused(_rejection(data))

    def fleet_map(self) -> MapMessage:
        """The map and roadmap the fleet uses, from the dispatcher's `map` queryable."""
        ok, data = self._query(self.keys.map(), b"")
        if not ok:
            raise ClientError(f"map query failed: {data[:200]!r}")
        return MapMessage.from_bytes(data)

    def fleet_status(self, timeout: float | None = None) -> FleetStatus:
        """The next `fleet/status` the dispatcher publishes (it does so every second)."""
        box: queue.Queue[bytes] = queue.Queue()
        sub = self._session.declare_subscriber(
            self.keys.fleet_status(), lambda s: box.put(s.payload.to_bytes()))
        try:
            data = box.get(timeout=timeout or max(self.timeout, 3.0))
        except queue.Empty:
            raise NoDispatcher("no fleet/status received: is the dispatcher running?") from None
        finally:
            sub.undeclare()
        return FleetStatus.from_bytes(data)

    def watch(self, order_id: str | None = None) -> OrderWatch:
        """Follow status updates of one order (or all with None); subscribe before submitting."""
        return OrderWatch(self._session, self.keys.order_status(order_id or "*"))

    def submit_and_wait(self, order: Order, timeout: float) -> OrderStatus:
        """Submit, then follow the order to a final state; returns the final status."""
        with self.watch(order.order_id) as w:
            self.submit(order)
            return w.final(order.order_id, timeout)


class OrderWatch:
    """An open subscription to order status updates."""

    def __init__(self, session: Any, key: str) -> None:
        self._box: queue.Queue[bytes] = queue.Queue()
        self._sub = session.declare_subscriber(key, lambda s: self._box.put(s.payload.to_bytes()))
        self._closed = threading.Event()

    def __enter__(self) -> OrderWatch:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if not self._closed.is_set():
            self._closed.set()
            self._sub.undeclare()

    def updates(self, timeout: float) -> Iterator[OrderStatus]:
        """Status messages as they arrive, until `timeout` seconds pass with none."""
        while True:
            try:
                data = self._box.get(timeout=timeout)
            except queue.Empty:
                return
            try:
                yield OrderStatus.from_bytes(data)
            except SchemaError:
                continue  # not ours to judge: the recorder keeps the raw bytes

    def final(self, order_id: str, timeout: float) -> OrderStatus:
        """Block until `order_id` reaches a final state; raise ClientError on timeout."""
        deadline = time.monotonic() + timeout
        last: OrderStatus | None = None
        while (left := deadline - time.monotonic()) > 0:
            for st in self.updates(min(left, 1.0)):
                if st.order_id != order_id:
                    continue
                last = st
                if st.state.final:
                    return st
                break
        state = last.state if last else "no status"
        raise ClientError(f"order {order_id!r} not final after {timeout:g} s (last: {state})")


def _rejection(data: bytes) -> OrderRejected:
    try:
        return OrderRejected.from_bytes(data)
    except SchemaError as exc:
        raise ClientError(f"undecodable error reply from the dispatcher: {exc}") from None


__all__ = ["ClientError", "FleetClient", "NoDispatcher", "OrderWatch", "Refused"]
