"""The zenoh seam every antfleet process shares: opening a session from its settings.

Kept apart from `schemas` (pydantic only) so models stay importable without the
transport.
"""

from fleetbus.session import open_session

__all__ = ["open_session"]
