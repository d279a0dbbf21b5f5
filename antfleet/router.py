"""The embedded router: a zenoh-python session in router mode until SIGINT/SIGTERM.

Secure by default. Without `--listen`, and without a config file that names its
own listen endpoints, it listens on loopback only (`DEFAULT_LISTEN`; zenoh's own
router default, `tcp/[::]:7447`, is every interface). Unless the file sets
`transport/link/rx/max_message_size`, reassembled messages are bounded by
`MAX_MESSAGE_SIZE` instead of zenoh's 1 GiB per link. Listening where other hosts
can reach it without TLS or without access control still works, with a warning.
"""

from __future__ import annotations

import ipaddress
import json
import sys
from collections.abc import Sequence
from typing import Any

from antfleet.signals import stop_event
from fleetbus import open_session
from schemas.transport import SessionSettings

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"
# The largest antfleet message is the map (schemas.fleet.MapMessage, at most 8 MiB of
# payload); every other message is at most 256 KiB. 10 MiB carries a full-size map
# plus its Zenoh framing (key, encoding, timestamp, attachment) with room to spare,
# and drops anything larger instead of reassembling up to 1 GiB for a peer.
MAX_MESSAGE_SIZE = 10 * 1024 * 1024
MAX_MESSAGE_SIZE_PATH = "transport/link/rx/max_message_size"
SECURE_SCHEMES = ("tls", "quic")


def _config(config_file: str | None) -> Any:
    import zenoh

    return zenoh.Config.from_file(config_file) if config_file else zenoh.Config()


def _get(conf: Any, path: str) -> Any:
    return json.loads(conf.get_json(path))


def file_listen(config_file: str) -> list[str] | None:
    """The router listen endpoints `config_file` sets itself; None if it leaves zenoh's default."""
    value = _get(_config(config_file), "listen/endpoints")
    if value == _get(_config(None), "listen/endpoints"):
        return None
    return list(value.get("router", [])) if isinstance(value, dict) else list(value)


def router_settings(listen: Sequence[str] | None, config_file: str | None) -> SessionSettings:
    """`listen` wins; else the file's own endpoints; else `DEFAULT_LISTEN` (loopback)."""
    endpoints = list(listen or ())
    if not endpoints:
        own = file_listen(config_file) if config_file else None
        endpoints = [DEFAULT_LISTEN] if own is None else own
    extra: dict[str, object] = {}
    default_bound = _get(_config(None), MAX_MESSAGE_SIZE_PATH)
    if _get(_config(config_file), MAX_MESSAGE_SIZE_PATH) == default_bound:
        extra[MAX_MESSAGE_SIZE_PATH] = MAX_MESSAGE_SIZE
    return SessionSettings(mode="router", listen=tuple(endpoints), config_file=config_file,
                           extra=extra)


def is_loopback(endpoint: str) -> bool:
    """`tcp/127.0.0.1:7447`, `tls/[::1]:7447`, `tcp/localhost:7447`: only this host can dial it."""
    address = endpoint.partition("/")[2].split("#", 1)[0].split("?", 1)[0]
    host = address.rpartition(":")[0].strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def exposure_warnings(listen: Sequence[str], config_file: str | None) -> list[str]:
    """One warning per endpoint other hosts can reach without TLS or without access control."""
    acl = _get(_config(config_file), "access_control/enabled") is True
    out = []
    for endpoint in listen:
        if is_loopback(endpoint):
            continue
        missing = [what for what, ok in (("TLS", endpoint.split("/")[0] in SECURE_SCHEMES),
                                         ("access control", acl)) if not ok]
        if missing:
            out.append(f"{endpoint} is reachable from other hosts without "
                       f"{' and '.join(missing)}: anyone who can dial it can drive the robots "
                       "(see deploy/README.md, TLS + access control)")
    return out


def run_router(listen: Sequence[str] | None, config_file: str | None = None) -> int:
    stop = stop_event()
    settings = router_settings(listen, config_file)
    for warning in exposure_warnings(settings.listen, config_file):
        print(f"antfleet router: WARNING: {warning}", file=sys.stderr, flush=True)
    with open_session(settings):
        where = ", ".join(settings.listen) or "no endpoint (connect only)"
        print(f"antfleet router listening on {where}", flush=True)
        stop.wait()
    print("antfleet router stopped", file=sys.stderr, flush=True)
    return 0
