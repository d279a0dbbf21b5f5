"""Untrusted bytes -> a message model, by topic; every failure a `VdaError` naming the field."""

from __future__ import annotations

from typing import TypeVar

from vda5050.errors import TopicError
from vda5050.messages.common import Decodable
from vda5050.messages.connection import Connection
from vda5050.messages.factsheet import Factsheet
from vda5050.messages.instant_actions import InstantActions
from vda5050.messages.order import Order
from vda5050.messages.state import State
from vda5050.topics import Topic

M = TypeVar("M", bound=Decodable)

MODELS: dict[Topic, type[Decodable]] = {
    Topic.ORDER: Order,
    Topic.INSTANT_ACTIONS: InstantActions,
    Topic.STATE: State,
    Topic.CONNECTION: Connection,
    Topic.FACTSHEET: Factsheet,
}


def parse(model: type[M], payload: bytes | bytearray | memoryview) -> M:
    """`payload` as a `model`; raises `VdaDecodeError` (size, JSON or fields), nothing else."""
    return model.from_bytes(payload)


def parse_message(which: Topic, payload: bytes | bytearray | memoryview) -> Decodable:
    """A payload received on topic `which` (visualization is not modelled: TopicError)."""
    model = MODELS.get(which)
    if model is None:
        raise TopicError(f"{which.value} messages are not modelled")
    return model.from_bytes(payload)


__all__ = ["MODELS", "parse", "parse_message"]
