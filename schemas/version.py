"""The installed antfleet distribution's version, for every package to stamp with.

It lives here, at the bottom of the layers, so `fleetlog` need not import the CLI
package for it; pyproject.toml stays its one source of truth.
"""

from __future__ import annotations

from importlib import metadata

__all__ = ["VERSION"]


def _installed() -> str:
    try:
        return metadata.version("antfleet")
    except metadata.PackageNotFoundError:  # a bare source tree, never installed
        return "0+unknown"


VERSION = _installed()
