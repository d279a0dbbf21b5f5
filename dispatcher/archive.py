"""Final orders leave memory: the order book keeps the open ones and the latest final ones.

A submit-then-cancel loop grew the order book, and with it every submission's work,
for ever. Past KEEP_FINAL final orders the oldest are archived: the journal holds
them (and answers for them), or, without a journal, a bounded index remembers
enough of each to refuse a reused id and to answer a repeated cancel.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from typing import Protocol

from schemas.config import DEFAULT_CLIENT
from schemas.orders import OrderState

KEEP_FINAL = 1000  # final orders kept whole in memory (status queries, republishing)
MEMORY_INDEX = 100_000  # archived orders an in-memory index remembers (no journal)


@dataclass(frozen=True)
class ArchivedOrder:
    """What is left in reach of a final order that left memory."""

    order_id: str
    content_key: str
    accepted_at: float
    state: OrderState
    reason: str | None = None
    owner: str = DEFAULT_CLIENT


class Archive(Protocol):
    def lookup(self, order_id: str) -> ArchivedOrder | None:
        """The archived order of that id, if any."""

    def add(self, order: ArchivedOrder) -> None:
        """Remember an order that leaves memory (the journal already holds it)."""


class MemoryArchive:
    """A bounded index, for a dispatcher without a journal: the oldest are forgotten."""

    def __init__(self, capacity: int = MEMORY_INDEX) -> None:
        self.capacity = capacity
        self._index: OrderedDict[str, ArchivedOrder] = OrderedDict()

    def lookup(self, order_id: str) -> ArchivedOrder | None:
        return self._index.get(order_id)

    def add(self, order: ArchivedOrder) -> None:
        self._index[order.order_id] = order
        while len(self._index) > self.capacity:
            self._index.popitem(last=False)

    def __len__(self) -> int:
        return len(self._index)


__all__ = ["KEEP_FINAL", "MEMORY_INDEX", "Archive", "ArchivedOrder", "MemoryArchive"]
