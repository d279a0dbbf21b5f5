"""Run the dashboard until a stop signal: bus bridge, optional client, uvicorn.

uvicorn serves on its own thread, so it installs no signal handlers of its own and
the process stops the antfleet way (`antfleet.signals`: an event on SIGINT, SIGTERM,
SIGHUP or the launcher's death, a watchdog for a stop that hangs). The listening
socket is bound here first, so a port in use is one clear line, and port 0 works.
"""

from __future__ import annotations

import dataclasses
import socket
import threading
from collections.abc import Callable
from dataclasses import dataclass

from dispatcher.client import CONNECT_TIMEOUT_S, FleetClient
from schemas.config import FleetConfig
from schemas.transport import SessionSettings

DEFAULT_LISTEN = "127.0.0.1:8080"
CLIENT_TIMEOUT_S = 5.0  # every submit or cancel gets its reply within this, or fails
STOP_WAIT_S = 5.0


class WebError(Exception):
    """The dashboard cannot start: a bad --listen, or the address is taken."""


@dataclass(frozen=True)
class WebOptions:
    settings: SessionSettings
    fleet: str = "default"
    listen: str = DEFAULT_LISTEN
    allow_submit: bool = False
    client_id: str = "local"
    config: FleetConfig | None = None


def parse_listen(text: str) -> tuple[str, int]:
    """`HOST:PORT` (IPv6 in brackets) as a bindable pair; WebError naming the value."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or int(port) > 65535:
        raise WebError(f"--listen {text!r}: expected HOST:PORT, e.g. {DEFAULT_LISTEN}")
    return host.strip("[]"), int(port)


def bind(listen: str) -> socket.socket:
    host, port = parse_listen(listen)
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise WebError(f"cannot listen on {listen}: {exc.strerror} (another dashboard? "
                       "pick another with --listen HOST:PORT)") from None
    sock.listen(128)
    sock.set_inheritable(True)
    return sock


def url_of(sock: socket.socket) -> str:
    host, port = sock.getsockname()[:2]
    return f"http://[{host}]:{port}/" if ":" in host else f"http://{host}:{port}/"


def serve(opts: WebOptions, stop: threading.Event, say: Callable[[str], None] = print) -> int:
    """Serve the dashboard until `stop` is set; 0, or 1 if the HTTP server died first."""
    import uvicorn  # here, so `up --web` and `demo --web` need not load the web stack

    from antfleet.web.app import Dashboard, build_app
    from antfleet.web.bridge import Bridge
    from antfleet.web.view import FleetView

    sock = bind(opts.listen)
    footprints = {r.robot_id: r.footprint for r in opts.config.robots} if opts.config else {}
    # Like every client: no router within the timeout is one line and exit 3, not a page
    # that waits in silence; once connected, the session follows a restarted router.
    settings = opts.settings if opts.settings.connect_timeout_s is not None else \
        dataclasses.replace(opts.settings, connect_timeout_s=CONNECT_TIMEOUT_S)
    view = FleetView(opts.fleet, footprints)
    if opts.config is not None:
        view.turn_threshold = opts.config.planner.turn_threshold_rad
    bridge = Bridge(settings, view)
    client = None
    try:
        if opts.allow_submit:
            client = FleetClient(settings, opts.fleet, timeout=CLIENT_TIMEOUT_S,
                                 client_id=opts.client_id)
        bridge.open()
        dash = Dashboard(bridge, client)
        config = uvicorn.Config(build_app(dash), log_level="warning", access_log=False,
                                timeout_graceful_shutdown=2, lifespan="on")
        server = uvicorn.Server(config)
        thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]},
                                  name="uvicorn", daemon=True)
        thread.start()
        mode = f"submit and cancel as client {opts.client_id!r}" if client else "read-only"
        say(f"antfleet web: dashboard of fleet {opts.fleet!r} at {url_of(sock)} ({mode}); "
            "Ctrl-C stops it")
        while not stop.is_set() and thread.is_alive():
            stop.wait(0.5)
        died = not thread.is_alive()
        dash.closing.set()  # ends the event streams, so uvicorn need not wait for them
        server.should_exit = True
        thread.join(STOP_WAIT_S)
        say("antfleet web: the HTTP server stopped by itself" if died else "antfleet web: stopped")
        return 1 if died else 0
    finally:
        sock.close()
        bridge.close()
        if client is not None:
            client.close()


__all__ = ["DEFAULT_LISTEN", "WebError", "WebOptions", "bind", "parse_listen", "serve",
           "url_of"]
