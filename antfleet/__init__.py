"""antfleet: the command line and the process launcher."""

from schemas.version import VERSION as __version__

__all__ = ["__version__"]
