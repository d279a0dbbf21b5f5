"""The official schemas' validators (shared with tests/vda5050) and a real MQTT broker.

`broker` starts Debian's `mosquitto` on a free loopback port (`make broker` installs
it), or pip's `amqtt` through `antfleet mqtt-broker` when mosquitto is absent; with
neither the tests that need one skip, saying so. `ANTFLEET_TEST_BROKER=amqtt` (or
`mosquitto`) picks one.
"""

from __future__ import annotations

import os
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from antfleet.launcher import mosquitto_exe
from tests.procs import free_port, spawn, wait_port
from tests.vda5050.conftest import schema_valid, validators  # noqa: F401 - fixtures
from vda5050.messages.factsheet import Factsheet
from vda5050_bridge.broker import amqtt_available

MOSQUITTO = mosquitto_exe()
AMQTT = amqtt_available()
NO_BROKER = ("no MQTT broker: neither Debian's mosquitto (`make broker` installs it as "
             "root) nor amqtt (pip install amqtt)")


def broker_kind() -> str | None:
    """The broker the tests run: ANTFLEET_TEST_BROKER, else mosquitto, else amqtt."""
    want = os.environ.get("ANTFLEET_TEST_BROKER")
    have = {"mosquitto": MOSQUITTO is not None, "amqtt": AMQTT}
    if want:
        return want if have.get(want) else None
    return next((k for k, ok in have.items() if ok), None)


class Broker:
    """One broker process on a free loopback port; `stop` and `start` again keep the port."""

    def __init__(self, tmp: Path, kind: str) -> None:
        self.kind = kind
        self.port = free_port()
        self.conf = tmp / "mosquitto.conf"
        # Listen on loopback only; no persistence, so each test starts with no retained state.
        self.conf.write_text(f"listener {self.port} 127.0.0.1\nallow_anonymous true\n"
                             "persistence false\n")
        self.log = tmp / f"{kind}.log"
        self.proc: subprocess.Popen[bytes] | None = None

    @property
    def url(self) -> str:
        return f"mqtt://127.0.0.1:{self.port}"

    def start(self) -> None:
        if self.kind == "amqtt":
            self.proc = spawn(["mqtt-broker", "--listen", f"127.0.0.1:{self.port}"],
                              self.log.with_suffix(f".{self._starts()}.log"))
            wait_port(self.port, 30.0)  # a Python start: slower than mosquitto's
            return
        assert MOSQUITTO is not None
        fh = open(self.log, "ab")  # noqa: SIM115 - closed with the process
        self.proc = subprocess.Popen([MOSQUITTO, "-c", str(self.conf)], stdout=fh,
                                     stderr=subprocess.STDOUT)
        wait_port(self.port)

    def _starts(self) -> int:
        return len(list(self.log.parent.glob(f"{self.kind}.*.log")))

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)


@pytest.fixture
def broker(tmp_path: Path) -> Iterator[Broker]:
    kind = broker_kind()
    if kind is None:
        pytest.skip(NO_BROKER)
    b = Broker(tmp_path, kind)
    b.start()
    try:
        yield b
    finally:
        b.stop()


def slower(sheet: Factsheet, speed_max: float) -> Factsheet:
    """`sheet` of an AGV whose top speed is `speed_max` m/s."""
    phys = sheet.physicalParameters.model_copy(update={"speedMax": speed_max})
    return sheet.model_copy(update={"physicalParameters": phys})
