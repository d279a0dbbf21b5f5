"""The dispatcher's one error base: a caller catches `DispatcherError` for all of them."""

from __future__ import annotations

__all__ = ["DispatcherError"]


class DispatcherError(Exception):
    """Base of every error the dispatcher package raises on purpose."""
