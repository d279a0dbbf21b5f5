"""Orders belong to the client that submitted them; operators may cancel any (the core)."""

from __future__ import annotations

import sqlite3
from pathlib import Path

from dispatcher.core import CancelRequested, OrderSubmitted
from dispatcher.journal import Journal
from schemas.config import ClientConfig, FleetConfig
from schemas.orders import (
    CancelAccepted,
    CancelRequest,
    Order,
    OrderAccepted,
    OrderRejected,
    OrderState,
    RejectCode,
)
from tests.dispatcher.harness import Harness, fast_fleet, order

LISTED = [ClientConfig(client_id="wms"), ClientConfig(client_id="mes"),
          ClientConfig(client_id="ops", operator=True)]


def _fleet(clients: list[ClientConfig] | None = None) -> FleetConfig:
    return fast_fleet(2).model_copy(update={"clients": clients or []})


class _Clients:
    """Submit and cancel as a named client, the way the service passes the key's chunk."""

    def __init__(self, h: Harness) -> None:
        self.h = h
        self.q = 1000

    def submit(self, client: str | None, o: Order) -> OrderAccepted | OrderRejected:
        self.q += 1
        self.h.feed(OrderSubmitted(self.h.now, self.q, o.to_bytes(), client))
        r = self.h.replies[self.q]
        return OrderAccepted.from_bytes(r.payload) if r.ok else \
            OrderRejected.from_bytes(r.payload)

    def cancel(self, client: str | None, oid: str) -> CancelAccepted | OrderRejected:
        self.q += 1
        self.h.feed(CancelRequested(self.h.now, self.q,
                                    CancelRequest(order_id=oid).to_bytes(), client))
        r = self.h.replies[self.q]
        return CancelAccepted.from_bytes(r.payload) if r.ok else \
            OrderRejected.from_bytes(r.payload)


def _refused(reply: object, code: RejectCode, *words: str) -> None:
    assert isinstance(reply, OrderRejected), reply
    assert reply.code == code, reply
    assert all(w in reply.message for w in words), reply.message


def test_a_client_cancels_its_own_order_but_not_anothers() -> None:
    h = Harness.make(_fleet(LISTED))
    c = _Clients(h)
    assert isinstance(c.submit("wms", order("o1", ("s01", 0, 300))), OrderAccepted)
    assert h.last_status("o1").owner == "wms"
    _refused(c.cancel("mes", "o1"), RejectCode.FORBIDDEN, "'wms'", "operator")
    assert h.last_status("o1").state != OrderState.CANCELLED  # nothing changed
    assert isinstance(c.cancel("wms", "o1"), CancelAccepted)
    assert h.last_status("o1").state == OrderState.CANCELLED


def test_an_operator_cancels_any_order() -> None:
    h = Harness.make(_fleet(LISTED))
    c = _Clients(h)
    c.submit("wms", order("o1", ("s01", 0, 300)))
    assert isinstance(c.cancel("ops", "o1"), CancelAccepted)
    assert isinstance(c.cancel("ops", "o1"), CancelAccepted)  # a retry: still ok


def test_a_client_not_listed_may_neither_submit_nor_cancel() -> None:
    h = Harness.make(_fleet(LISTED))
    c = _Clients(h)
    c.submit("wms", order("o1", ("s01", 0, 300)))
    _refused(c.submit("intruder", order("o2", ("s02", 0, 300))), RejectCode.FORBIDDEN,
             "'intruder'", "clients")
    _refused(c.cancel("intruder", "o1"), RejectCode.FORBIDDEN, "'intruder'")
    assert h.core.book.find("o2") is None
    assert h.last_status("o1").state != OrderState.CANCELLED


def test_a_key_naming_no_valid_client_is_refused() -> None:
    """A wildcard or malformed last chunk (the service passes None): refused, named."""
    h = Harness.make(_fleet())
    c = _Clients(h)
    _refused(c.submit(None, order("o1", ("s01", 0, 300))), RejectCode.FORBIDDEN,
             "orders/submit/<client_id>")
    _refused(c.cancel(None, "o1"), RejectCode.FORBIDDEN)


def test_an_id_taken_by_another_client_is_refused_even_with_the_same_content() -> None:
    """A resubmission is idempotent for its owner only; to anyone else the id is taken."""
    h = Harness.make(_fleet())
    c = _Clients(h)
    o = order("o1", ("s01", 0, 300))
    c.submit("wms", o)
    again = c.submit("wms", o)
    assert isinstance(again, OrderAccepted) and again.duplicate
    _refused(c.submit("mes", o), RejectCode.DUPLICATE_ID, "another client")


def test_without_listed_clients_every_client_owns_what_it_submits() -> None:
    """An open fleet (no `clients`): any id may submit; ownership still holds; the bare
    key's default client is one more client."""
    h = Harness.make(_fleet())
    c = _Clients(h)
    c.submit("web", order("o1", ("s01", 0, 300)))
    assert isinstance(h.submit(order("o2", ("s02", 0, 300))), OrderAccepted)  # bare key
    assert h.last_status("o2").owner == "local"
    _refused(c.cancel("local", "o1"), RejectCode.FORBIDDEN)
    assert isinstance(c.cancel("web", "o1"), CancelAccepted)


def test_the_owner_survives_a_restart_and_archiving(tmp_path: Path) -> None:
    j = Journal(tmp_path / "j.db")
    h = Harness.make(_fleet(LISTED), journal=j)
    c = _Clients(h)
    c.submit("wms", order("o1", ("s01", 0, 300)))
    c.submit("wms", order("o2", ("s02", 0, 300)))
    c.cancel("wms", "o2")
    j.close()
    j2 = Journal(tmp_path / "j.db")
    h2 = Harness.make(_fleet(LISTED), journal=j2, snapshot=j2.load(keep_final=0))
    c2 = _Clients(h2)
    _refused(c2.cancel("mes", "o1"), RejectCode.FORBIDDEN, "'wms'")
    _refused(c2.cancel("mes", "o2"), RejectCode.FORBIDDEN, "'wms'")  # archived: journal
    assert isinstance(c2.cancel("wms", "o2"), CancelAccepted)
    j2.close()


def test_a_journal_from_before_owners_is_migrated(tmp_path: Path) -> None:
    """Orders of a journal written before the owner column belong to the default client."""
    path = tmp_path / "old.db"
    j = Journal(path)
    h = Harness.make(_fleet(), journal=j)
    h.submit(order("o1", ("s01", 0, 300)))
    j.close()
    db = sqlite3.connect(path)
    db.execute("ALTER TABLE orders DROP COLUMN owner")
    db.commit()
    db.close()
    j2 = Journal(path)
    snap = j2.load()
    assert [o.owner for o in snap.orders] == ["local"]
    j2.close()
