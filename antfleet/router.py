"""The embedded router: a zenoh-python session in router mode until SIGINT/SIGTERM."""

from __future__ import annotations

import sys

from antfleet.signals import stop_event
from schemas.transport import SessionSettings, open_session


def run_router(listen: tuple[str, ...], config_file: str | None = None) -> int:
    stop = stop_event()
    settings = SessionSettings(mode="router", listen=listen, config_file=config_file)
    with open_session(settings):
        where = ", ".join(listen) if listen else f"the endpoints of {config_file}"
        print(f"antfleet router listening on {where}", flush=True)
        stop.wait()
    print("antfleet router stopped", file=sys.stderr, flush=True)
    return 0
