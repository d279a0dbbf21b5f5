"""The dashboard server over HTTP, on a real router with no dispatcher behind it."""

from __future__ import annotations

import json
import re
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import pytest

from antfleet.web import server as server_mod
from antfleet.web.server import WebError, WebOptions, bind, parse_listen, serve
from schemas.transport import SessionSettings
from tests.procs import wait_for

pytestmark = pytest.mark.e2e


@contextmanager
def dashboard(router: str, allow_submit: bool) -> Iterator[str]:
    """`serve` on a free port in a thread; yields its URL, stops it and checks it ended."""
    lines: list[str] = []
    stop = threading.Event()
    opts = WebOptions(settings=SessionSettings(connect=(router,)), fleet="web-test",
                      listen="127.0.0.1:0", allow_submit=allow_submit)
    result: list[int] = []
    t = threading.Thread(target=lambda: result.append(serve(opts, stop, lines.append)))
    t.start()
    try:
        wait_for(lambda: any("http://" in line for line in lines) or not t.is_alive(), 30,
                 "the dashboard to listen")
        yield next(w for line in lines for w in line.split() if w.startswith("http://"))
    finally:
        stop.set()
        t.join(20)
    assert not t.is_alive() and result == [0], lines


def post(url: str, body: bytes, headers: dict[str, str] | None = None) -> tuple[int, Any]:
    req = urllib.request.Request(url, data=body, method="POST", headers={
        "Content-Type": "application/json", **(headers or {})})
    try:
        with urllib.request.urlopen(req, timeout=30) as res:
            return res.status, json.loads(res.read())
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read())


def test_page_assets_and_stream(router: str) -> None:
    """The page and its assets are served locally; the stream says hello, then frames."""
    with dashboard(router, allow_submit=False) as url:
        with urllib.request.urlopen(url, timeout=10) as res:
            page = res.read().decode()
        assert "/static/app.js" in page and not re.search(r'(src|href)="(https?:)?//', page)
        for asset in ("static/app.js", "static/style.css"):
            with urllib.request.urlopen(url + asset, timeout=10) as res:
                assert res.status == 200
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(url + "api/map", timeout=10)
        assert err.value.code == 404  # no dispatcher, no map
        with urllib.request.urlopen(url + "api/stream", timeout=10) as res:
            head = [res.readline().decode().strip() for _ in range(6)]
        assert head[0] == "event: hello" and '"allow_submit": false' in head[1]
        assert "event: frame" in head and json.loads(head[4][len("data: "):])["robots"] == []
        code, reply = post(url + "api/submit", b"{}")
        assert (code, reply["code"]) == (403, "read_only")


def test_actions_refuse_bad_requests(router: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Not JSON, another origin, too big, a bad form: refused with a code, before the bus;
    a good form with no dispatcher answers 'unreachable' within the client's timeout."""
    monkeypatch.setattr(server_mod, "CLIENT_TIMEOUT_S", 1.0)
    with dashboard(router, allow_submit=True) as url:
        sub = url + "api/submit"
        assert post(sub, b"x", {"Content-Type": "text/plain"})[0] == 415
        assert post(sub, b"{}", {"Origin": "http://evil.example"})[1]["code"] == "forbidden"
        assert post(sub, b"{" * 20_000)[1]["code"] == "too_large"
        assert post(sub, b"{nope")[0] == 400
        code, reply = post(sub, json.dumps({"station": "s01", "earliest": 9,
                                            "latest": 1}).encode())
        assert (code, reply["code"]) == (422, "malformed") and "earliest" in reply["message"]
        t0 = time.monotonic()
        code, reply = post(sub, json.dumps({"station": "s01", "earliest": 0,
                                            "latest": 10}).encode())
        assert (code, reply["code"]) == (504, "unreachable"), reply
        assert time.monotonic() - t0 < 1.0 + 3.0 + 5.0  # timeout, hand-over margin, slack
        assert post(url + "api/cancel", b'{"order_id": "a b"}')[1]["code"] == "malformed"


def test_listen_address_is_checked() -> None:
    """A bad --listen or a taken port is one WebError naming it."""
    with pytest.raises(WebError, match="HOST:PORT"):
        parse_listen("8080")
    sock = bind("127.0.0.1:0")
    try:
        with pytest.raises(WebError, match="cannot listen"):
            bind(f"127.0.0.1:{sock.getsockname()[1]}")
    finally:
        sock.close()


def test_no_router_is_one_error_not_a_silent_wait(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without a router the server gives up within its connect timeout, naming where."""
    from dispatcher.client import NoRouter
    from tests.procs import endpoint, free_port

    monkeypatch.setattr(server_mod, "CONNECT_TIMEOUT_S", 1.0)
    ep = endpoint(free_port())
    opts = WebOptions(settings=SessionSettings(connect=(ep,)), listen="127.0.0.1:0")
    with pytest.raises(NoRouter, match=ep):
        serve(opts, threading.Event(), lambda line: None)
