"""antfleet: the command line and the process launcher."""

from __future__ import annotations


def __getattr__(name: str) -> str:
    # Lazy: `python -m antfleet` imports this package before antfleet/__main__.py can
    # catch a Ctrl-C, so it imports nothing (the version needs schemas and pydantic).
    if name == "__version__":
        from schemas.version import VERSION

        return VERSION
    raise AttributeError(f"module 'antfleet' has no attribute {name!r}")


__all__ = ["__version__"]
