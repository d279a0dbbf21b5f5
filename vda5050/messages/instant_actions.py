"""The `instantActions` message, master control to AGV (6.9)."""

from __future__ import annotations

from vda5050.messages.common import Action, Header


class InstantActions(Header):
    actions: list[Action]


__all__ = ["InstantActions"]
