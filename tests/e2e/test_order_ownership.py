"""Orders belong to their client, enforced by a real router and a real dispatcher.

Certificates from deploy/secure/gen_certs.sh and the ACL from deploy/secure/gen_acl.py
for a fleet that lists three clients (wms, mes, and ops, an operator); `antfleet
router` enforces the ACL and `antfleet dispatcher` runs under its own certificate.
Each client connects with its own certificate through `FleetClient`.
"""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from dispatcher.client import FleetClient, NoDispatcher, Refused
from schemas.orders import Order, OrderState, RejectCode, TaskSpec, TimeWindow
from schemas.transport import SessionSettings
from tests.e2e.secure import secure_router
from tests.procs import spawn, stop

pytestmark = [
    pytest.mark.e2e,
    pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl is not installed"),
]

FLEET = "owned"
FLEET_TOML = f"""
fleet = "{FLEET}"
[[robots]]
robot_id = "r1"
start = "dock1"
[[clients]]
client_id = "wms"
[[clients]]
client_id = "mes"
[[clients]]
client_id = "ops"
operator = true
"""
DENIED_TIMEOUT_S = 2.0  # a query the router drops gets no reply: FleetClient gives up


@dataclass
class OwnedFleet:
    endpoint: str
    confs: Path

    def client(self, cert: str, client_id: str | None = None,
               timeout: float = 20.0) -> FleetClient:
        """A FleetClient with `cert`'s credentials, asking as `client_id` (default: its own)."""
        settings = SessionSettings(mode="client", connect=(self.endpoint,),
                                   config_file=str(self.confs / f"client-{cert}.json5"))
        return FleetClient(settings, FLEET, timeout=timeout, client_id=client_id or cert)


@pytest.fixture(scope="module")
def owned(tmp_path_factory: pytest.TempPathFactory) -> Iterator[OwnedFleet]:
    tmp = tmp_path_factory.mktemp("owned")
    with secure_router(tmp, FLEET_TOML) as endpoint:
        dispatcher = spawn(["dispatcher", "--config", str(tmp / "fleet.toml"), "--connect",
                            endpoint, "--zenoh-config", str(tmp / "conf" / "dispatcher.json5")],
                           tmp / "dispatcher.log")
        try:
            yield OwnedFleet(endpoint, tmp / "conf")
        finally:
            stop(dispatcher)


def _order(oid: str) -> Order:
    return Order(order_id=oid, tasks=[TaskSpec(task_id="t1", station="s01",
                                               window=TimeWindow(earliest=0, latest=600))])


def test_only_the_owner_or_an_operator_cancels(owned: OwnedFleet) -> None:
    """wms's order: mes is refused (forbidden, naming the owner); ops, an operator, cancels."""
    with owned.client("wms") as wms, owned.client("mes") as mes, owned.client("ops") as ops:
        wms.submit(_order("o1"))  # the first call waits for the dispatcher (timeout 20 s)
        with pytest.raises(Refused) as refused:
            mes.cancel("o1")
        assert refused.value.rejection.code == RejectCode.FORBIDDEN
        assert "'wms'" in refused.value.rejection.message
        assert wms.order_status("o1", timeout=5.0).state != OrderState.CANCELLED
        assert ops.cancel("o1").state == OrderState.CANCELLED
        wms.submit(_order("o2"))
        assert wms.cancel("o2").state == OrderState.CANCELLED
        assert wms.order_status("o2", timeout=5.0).owner == "wms"


def test_a_client_cannot_ask_under_another_clients_name(owned: OwnedFleet) -> None:
    """mes's certificate asking on wms's keys gets no answer at all (the router drops the
    query); the same session on its own keys is answered (the positive control)."""
    with owned.client("wms") as wms:
        wms.submit(_order("o3"))
    with owned.client("mes", timeout=20.0) as own:
        with pytest.raises(Refused) as refused:  # answered: the dispatcher is there
            own.cancel("no-such-order")
        assert refused.value.rejection.code == RejectCode.UNKNOWN_ORDER
    with owned.client("mes", client_id="wms", timeout=DENIED_TIMEOUT_S) as forged:
        with pytest.raises(NoDispatcher):
            forged.cancel("o3")
        with pytest.raises(NoDispatcher):
            forged.submit(_order("o4"))
    with owned.client("wms") as wms:
        assert wms.order_status("o3", timeout=5.0).state != OrderState.CANCELLED
        with pytest.raises(Refused):  # o4 was never accepted: no such order to cancel
            wms.cancel("o4")
