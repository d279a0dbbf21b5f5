"""The dashboard's HTTP side (Starlette): the page, the map, a live stream, two actions.

`/api/stream` is a server-sent event stream: one `frame` every FRAME_S (10 Hz) with
the robots and whatever else changed since the page's last frame. Submit and cancel
go through `FleetClient` on a worker thread, bounded by its reply timeout and a
little more, two at a time; they exist only with `allow_submit`. A POST must be JSON
(a cross-site form cannot send that without a preflight this server never answers)
and, when the browser names an Origin, from this very host.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import threading
import time
from collections.abc import AsyncIterator
from dataclasses import dataclass, field
from typing import Any

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response, StreamingResponse
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from antfleet.web.bridge import Bridge
from antfleet.web.forms import FormError, order_from_form
from dispatcher.client import ClientError, FleetClient, Refused

FRAME_S = 0.1  # robots drawn at up to 10 Hz
PUMP_S = 0.05
MAX_BODY = 16 * 1024
CALL_MARGIN_S = 3.0  # beyond the client's own reply timeout, for the thread hand-over
MAX_CALLS = 2


@dataclass
class Dashboard:
    """What the routes share: the bus bridge, the optional client, the stop flag."""

    bridge: Bridge
    client: FleetClient | None = None
    closing: threading.Event = field(default_factory=threading.Event)
    started: float = field(default_factory=time.time)
    _calls: asyncio.Semaphore | None = None

    @property
    def allow_submit(self) -> bool:
        return self.client is not None

    def fleet_now(self) -> float | None:
        clock = self.bridge.view.clock
        return clock.now() if clock is not None else None

    def pump(self) -> None:
        self.bridge.pump()
        now = self.fleet_now()
        if now is not None:
            self.bridge.view.advance(now)
        self.bridge.view.dropped["queue_full"] = self.bridge.dropped_by_queue()


def _static_dir() -> str:
    from importlib.resources import files

    return str(files("antfleet.web") / "static")


def build_app(dash: Dashboard) -> Starlette:
    static = _static_dir()

    @contextlib.asynccontextmanager
    async def lifespan(app: Starlette) -> AsyncIterator[None]:
        dash._calls = asyncio.Semaphore(MAX_CALLS)
        task = asyncio.create_task(_pump_loop(dash))
        try:
            yield
        finally:
            dash.closing.set()
            task.cancel()

    async def index(request: Request) -> Response:
        return FileResponse(f"{static}/index.html", headers={"Cache-Control": "no-store"})

    async def map_route(request: Request) -> Response:
        data = dash.bridge.view.map_json
        if data is None:
            return JSONResponse({"error": "no map from the dispatcher yet"}, status_code=404)
        return Response(data, media_type="application/json")

    async def stream(request: Request) -> Response:
        return StreamingResponse(_frames(dash), media_type="text/event-stream",
                                 headers={"Cache-Control": "no-store"})

    async def submit(request: Request) -> Response:
        return await _action(dash, request, _submit)

    async def cancel(request: Request) -> Response:
        return await _action(dash, request, _cancel)

    routes = [
        Route("/", index),
        Route("/api/map", map_route),
        Route("/api/stream", stream),
        Route("/api/submit", submit, methods=["POST"]),
        Route("/api/cancel", cancel, methods=["POST"]),
        Mount("/static", StaticFiles(directory=static), name="static"),
    ]
    return Starlette(routes=routes, lifespan=lifespan)


async def _pump_loop(dash: Dashboard) -> None:
    while not dash.closing.is_set():
        try:
            dash.pump()
        except Exception:  # noqa: BLE001 - a dead pump would freeze the page for good
            dash.bridge.view.dropped["failed"] += 1
        await asyncio.sleep(PUMP_S)


async def _frames(dash: Dashboard) -> AsyncIterator[str]:
    view = dash.bridge.view
    hello = {"fleet": view.fleet, "allow_submit": dash.allow_submit,
             "client_id": dash.client.client_id if dash.client else None}
    yield f"event: hello\ndata: {json.dumps(hello)}\n\n"
    seen = 0
    while not dash.closing.is_set():
        frame = view.changes(seen, dash.fleet_now())
        seen = frame["seq"]
        yield f"event: frame\ndata: {json.dumps(frame, separators=(',', ':'))}\n\n"
        await asyncio.sleep(FRAME_S)


async def _action(dash: Dashboard, request: Request, call: Any) -> Response:
    """Check a POST (read-only server, JSON, same origin, size), then run `call`."""
    if dash.client is None:
        return _refusal(403, "read_only", "this dashboard is read-only (start it with "
                        "--allow-submit to submit and cancel)")
    if request.headers.get("content-type", "").split(";")[0].strip() != "application/json":
        return _refusal(415, "malformed", "the request must be application/json")
    origin = request.headers.get("origin")
    if origin is not None and origin.split("://", 1)[-1] != request.headers.get("host"):
        return _refusal(403, "forbidden", f"origin {origin[:100]!r} is not this dashboard")
    body = b""
    async for chunk in request.stream():
        body += chunk
        if len(body) > MAX_BODY:
            return _refusal(413, "too_large", f"the request is over {MAX_BODY} bytes")
    try:
        form = json.loads(body)
    except (ValueError, RecursionError):
        return _refusal(400, "malformed", "the request is not JSON")
    assert dash._calls is not None
    async with dash._calls:
        try:
            return await call(dash.client, form)
        except FormError as exc:
            return _refusal(422, exc.code, str(exc))
        except Refused as exc:
            r = exc.rejection
            return _refusal(409, r.code.value, r.message, r.order_id)
        except (ClientError, TimeoutError) as exc:
            return _refusal(504, "unreachable", str(exc) or "no reply from the fleet in time")


async def _in_thread(client: FleetClient, fn: Any, *args: Any) -> Any:
    return await asyncio.wait_for(asyncio.to_thread(fn, *args),
                                  timeout=client.timeout + CALL_MARGIN_S)


async def _submit(client: FleetClient, form: Any) -> Response:
    order = order_from_form(form, default_id=f"web-{int(time.time() * 1000)}")
    ok = await _in_thread(client, client.submit, order)
    return JSONResponse({"ok": True, "order_id": ok.order_id, "state": ok.state,
                         "duplicate": ok.duplicate, "at_risk": ok.at_risk})


async def _cancel(client: FleetClient, form: Any) -> Response:
    oid = form.get("order_id") if isinstance(form, dict) else None
    if not isinstance(oid, str) or not oid:
        raise FormError("order_id: missing")
    try:
        ok = await _in_thread(client, client.cancel, oid[:100])
    except ValueError as exc:  # an id the CancelRequest model refuses
        raise FormError(str(exc)[:300]) from None
    return JSONResponse({"ok": True, "order_id": ok.order_id, "state": ok.state})


def _refusal(status: int, code: str, message: str, order_id: str | None = None) -> Response:
    return JSONResponse({"ok": False, "code": code, "message": message[:1024],
                         "order_id": order_id}, status_code=status)


__all__ = ["FRAME_S", "Dashboard", "build_app"]
