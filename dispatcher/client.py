"""FleetClient: submit, cancel, status and watch over Zenoh, as users and the CLI do.

Replies come from the dispatcher's `orders/submit` and `orders/cancel`
queryables; order progress is followed on `orders/<id>/status`.
"""

from __future__ import annotations

import dataclasses
import queue
import threading
import time
from collections.abc import Callable, Iterator
from types import TracebackType
from typing import Any

from dispatcher.errors import DispatcherError
from fleetbus import open_session
from schemas.common import MAX_TEXT
from schemas.errors import SchemaError
from schemas.fleet import FleetStatus, MapMessage
from schemas.keys import DEFAULT_CLIENT, FleetKeys, check_id
from schemas.orders import (
    CancelAccepted,
    CancelRequest,
    Order,
    OrderAccepted,
    OrderRejected,
    OrderStatus,
)
from schemas.robot import PauseReply, PauseRequest
from schemas.transport import SessionSettings

CONNECT_TIMEOUT_S = 5.0  # how long a client looks for a router before it says there is none
POLL_S = 3.0  # a watch with no update for this long asks for the status itself
POLL_TIMEOUT_S = 2.0


class ClientError(DispatcherError):
    """Base of the client's errors."""


class Unreachable(ClientError):
    """No fleet answered in time: no router, or no dispatcher behind it."""


class NoRouter(Unreachable):
    """No Zenoh router accepted the connection within the connect timeout."""


class NoDispatcher(Unreachable):
    """No dispatcher answered in time."""


class WaitTimeout(Unreachable):
    """An order did not reach a final state within the time the caller allowed."""


class NoRobot(Unreachable):
    """No robot (agent or VDA 5050 bridge) answered on its pause key in time."""


class RobotRefused(ClientError):
    """The robot answered a pause or resume with an error."""


class Refused(ClientError):
    """The dispatcher refused the request; `rejection` holds its reply."""

    def __init__(self, rejection: OrderRejected) -> None:
        who = f"order {rejection.order_id!r}" if rejection.order_id else "request"
        super().__init__(f"{who} refused ({rejection.code}): {rejection.message}")
        self.rejection = rejection


class FleetClient:
    """A client session on one fleet's bus."""

    def __init__(self, settings: SessionSettings, fleet: str = "default",
                 timeout: float = 5.0, connect_timeout: float = CONNECT_TIMEOUT_S,
                 client_id: str = DEFAULT_CLIENT) -> None:
        self.keys = FleetKeys(fleet)
        self.client_id = check_id(client_id, "client_id")  # the orders it submits are its own
        self.timeout = timeout
        if settings.connect_timeout_s is None:
            settings = dataclasses.replace(settings, connect_timeout_s=connect_timeout)
        self._session: Any = _open(settings)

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
        ok, data = self._query(self.keys.orders_submit(self.client_id), payload)
        if ok:
            return OrderAccepted.from_bytes(data)
        raise Refused(_rejection(data))

    def submit(self, order: Order) -> OrderAccepted:
        """Submit an order; returns the acceptance or raises Refused."""
        return self.submit_raw(order.to_bytes())

    def cancel(self, order_id: str) -> CancelAccepted:
        ok, data = self._query(self.keys.orders_cancel(self.client_id),
                               CancelRequest(order_id=order_id).to_bytes())
        if ok:
            return CancelAccepted.from_bytes(data)
        raise Refused(_rejection(data))

    def pause(self, robot_id: str, paused: bool = True) -> PauseReply:
        """Pause (or resume, `paused=False`) one robot: asks the robot itself, on
        `robots/<id>/pause`. Raises NoRobot when nothing answers within the timeout."""
        key = self.keys.robot_pause(check_id(robot_id, "robot_id"))
        payload = PauseRequest(paused=paused).to_bytes()
        deadline = time.monotonic() + self.timeout
        while True:  # the router may not yet know the robot's queryable right after start
            for reply in self._session.get(key, payload=payload, timeout=self.timeout):
                if reply.ok is None:
                    text = reply.err.payload.to_bytes()[:MAX_TEXT].decode(errors="replace")
                    raise RobotRefused(f"robot {robot_id!r} refused: {text}")
                try:
                    return PauseReply.from_bytes(reply.ok.payload.to_bytes())
                except SchemaError as exc:
                    raise RobotRefused(f"robot {robot_id!r}: bad reply: {exc}") from None
            if time.monotonic() >= deadline:
                raise NoRobot(f"robot {robot_id!r} did not answer on {key} within "
                              f"{self.timeout:g} s: no such robot, it is not running, or "
                              "this client may not pause robots")
            time.sleep(0.1)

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

    def alive_tokens(self, key: str, timeout: float) -> set[str]:
        """Keys of the liveliness tokens alive under `key` (a liveliness query)."""
        replies = self._session.liveliness().get(key, timeout=timeout)
        return {str(r.ok.key_expr) for r in replies if r.ok is not None}

    def order_status(self, order_id: str, timeout: float | None = None) -> OrderStatus:
        """The order's status as the dispatcher holds it now (a get on its status key)."""
        key = self.keys.order_status(order_id)
        for reply in self._session.get(key, timeout=timeout or self.timeout):
            if reply.ok is not None:
                return OrderStatus.from_bytes(reply.ok.payload.to_bytes())
            raise Refused(_rejection(reply.err.payload.to_bytes()))
        raise NoDispatcher(f"no dispatcher answered on {key} within {timeout or self.timeout:g} s")

    def watch(self, order_id: str | None = None) -> OrderWatch:
        """Follow status updates of one order (or all with None); subscribe before submitting.

        While nothing arrives for POLL_S, the watch asks for the status itself, so an
        update missed in a router or dispatcher restart is made good."""
        return OrderWatch(self._session, self.keys.order_status(order_id or "*"),
                          self._poll)

    def _poll(self, order_id: str) -> OrderStatus | None:
        try:
            return self.order_status(order_id, timeout=POLL_TIMEOUT_S)
        except (ClientError, SchemaError):
            return None  # no dispatcher right now: the subscription may still deliver

    def submit_and_wait(self, order: Order, timeout: float) -> OrderStatus:
        """Submit, then follow the order to a final state; returns the final status."""
        with self.watch(order.order_id) as w:
            self.submit(order)
            return w.final(order.order_id, timeout)


class OrderWatch:
    """An open subscription to order status updates."""

    def __init__(self, session: Any, key: str,
                 poll: Callable[[str], OrderStatus | None] | None = None) -> None:
        self._box: queue.Queue[bytes] = queue.Queue()
        self._sub = session.declare_subscriber(key, lambda s: self._box.put(s.payload.to_bytes()))
        self._closed = threading.Event()
        self._poll = poll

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

    def progress(self, order_id: str, timeout: float) -> Iterator[OrderStatus]:
        """Each status of `order_id` as it arrives, ending with its final one.

        Raises WaitTimeout when `timeout` seconds pass before it is final."""
        deadline = time.monotonic() + timeout
        last: OrderStatus | None = None
        heard = time.monotonic()
        while (left := deadline - time.monotonic()) > 0:
            got: OrderStatus | None = None
            for st in self.updates(min(left, 1.0)):
                if st.order_id == order_id:
                    got = st
                    break
            if got is None and self._poll is not None and time.monotonic() - heard > POLL_S:
                heard = time.monotonic()
                got = self._poll(order_id)
            if got is None:
                continue
            heard = time.monotonic()
            last = got
            yield got
            if got.state.final:
                return
        state = last.state if last else "no status"
        raise WaitTimeout(f"order {order_id!r} not final after {timeout:g} s (last: {state})")

    def final(self, order_id: str, timeout: float) -> OrderStatus:
        """Block until `order_id` reaches a final state; raise WaitTimeout on timeout."""
        for st in self.progress(order_id, timeout):
            if st.state.final:
                return st
        raise AssertionError("unreachable: progress() ends with a final status or raises")


def _open(settings: SessionSettings) -> Any:
    """A session, or NoRouter naming where it looked (zenoh raises its own ZError)."""
    try:
        return open_session(settings)
    except Exception as exc:  # noqa: BLE001 - zenoh.ZError is not importable without zenoh
        where = ", ".join(settings.connect) or f"the endpoints of {settings.config_file}"
        raise NoRouter(f"no router at {where} (gave up after {settings.connect_timeout_s:g} s): "
                       f"is antfleet up running? ({str(exc).split(' at ')[0]})") from None


def _rejection(data: bytes) -> OrderRejected:
    try:
        return OrderRejected.from_bytes(data)
    except SchemaError as exc:
        raise ClientError(f"undecodable error reply from the dispatcher: {exc}") from None


__all__ = ["CONNECT_TIMEOUT_S", "ClientError", "FleetClient", "NoDispatcher", "NoRouter",
           "OrderWatch", "Refused", "Unreachable", "WaitTimeout"]
