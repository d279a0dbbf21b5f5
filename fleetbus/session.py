"""Open a zenoh session from `SessionSettings` (the one place a zenoh.Config is built)."""

from __future__ import annotations

from schemas.transport import SessionSettings

__all__ = ["open_session"]


def open_session(settings: SessionSettings):  # type: ignore[no-untyped-def]
    """Open a zenoh session with `settings` (the one place a zenoh.Config is built).

    zenoh is imported here, not at module level, so a process that never opens a
    session does not pay for loading it.
    """
    import zenoh

    conf = zenoh.Config.from_file(settings.config_file) if settings.config_file else zenoh.Config()
    for path, value in settings.entries():
        if settings.config_file and path in ("mode",) and _has(conf, path):
            continue
        conf.insert_json5(path, value)
    return zenoh.open(conf)


def _has(conf: object, path: str) -> bool:
    try:
        return conf.get_json(path) not in ("null", "")  # type: ignore[attr-defined]
    except Exception:  # zenoh raises its own error type for unknown paths
        return False
