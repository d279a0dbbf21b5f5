"""The dashboard in a real headless Chromium, on a live fleet (router, dispatcher, 2 agents,
web server at x20): robots move, a submitted order completes, a cancel shows, a bad
station shows the rejection's code.

Waits are bounded in fleet time with a stated margin (the machine may be loaded);
screenshots go to the test's tmp dir, and to $ANTFLEET_WEB_SCREENSHOT when set (the
README's picture is made that way).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.procs import free_port, spawn, stop, wait_for
from tests.reliability.harness import FLEET, Fleet, fleet

pytestmark = pytest.mark.e2e

SPEED = 20.0
ROBOTS = 2
# A one-task order on the 20 m warehouse: a robot at a dock drives at most ~40 m and
# serves 2 s, well under 120 fleet s; 120 fleet s are 6 s wall at x20, waited for with a
# margin of x4 for a loaded machine (and never less than 20 s wall).
ORDER_FLEET_S = 120.0
MARGIN = 4.0
# A reply to a submit or cancel (wall time: FleetClient's 5 s timeout), a page element
# appearing, or a status put after a reply: x4 the client's timeout.
REPLY_MS = 20_000
SCREENSHOT_ENV = "ANTFLEET_WEB_SCREENSHOT"


def chromium() -> str:
    """Debian's chromium (`make test` installs it): a missing browser fails the test."""
    path = os.environ.get("ANTFLEET_CHROMIUM") or shutil.which("chromium")
    if not path:
        pytest.fail("no chromium on PATH: `make test` installs Debian's package "
                    "(apt-get install -y chromium, as root); or set ANTFLEET_CHROMIUM")
    return path


def wall_ms(fleet_s: float) -> float:
    """Milliseconds of wall time `fleet_s` fleet seconds take at SPEED, with MARGIN."""
    return max(20.0, fleet_s / SPEED * MARGIN) * 1000.0


@pytest.fixture
def web(tmp_path: Path) -> Iterator[tuple[Fleet, str, subprocess.Popen[bytes]]]:
    chromium()  # before a fleet is started for nothing
    with fleet(tmp_path, ROBOTS, SPEED) as f:
        port = free_port()
        log = tmp_path / "web.log"
        proc = spawn(["web", "--listen", f"127.0.0.1:{port}", "--connect", f.endpoint,
                      "--fleet", FLEET, "--config", str(f.config), "--allow-submit"], log)
        try:
            wait_for(lambda: "dashboard of fleet" in log.read_text(errors="replace")
                     or proc.poll() is not None, 60, "the web server to serve")
            assert proc.poll() is None, log.read_text()
            yield f, f"http://127.0.0.1:{port}/", proc
        finally:
            code = stop(proc)
            print(log.read_text(errors="replace")[-2000:])
            assert code == 0, f"web server exited {code} on SIGINT"


def test_dashboard_in_a_real_browser(web: tuple[Fleet, str, subprocess.Popen[bytes]],
                                     tmp_path: Path) -> None:
    """Robots move; submit completes; cancel shows cancelled; unknown_station is shown."""
    from playwright.sync_api import sync_playwright

    f, url, proc = web
    stations = sorted(s.name for s in f.client.fleet_map().stations
                      if not s.name.startswith("dock"))
    t0 = time.monotonic()
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium(), headless=True)
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            page.goto(url)
            page.wait_for_selector("#submit-pane:not([hidden])", timeout=REPLY_MS)
            page.wait_for_selector(f'.station[data-station="{stations[0]}"]', timeout=REPLY_MS)
            page.wait_for_selector('g.robot[data-robot="r1"]', timeout=REPLY_MS)

            # An order through the form (station picked on the map): accepted, then completed.
            page.click(f'.station[data-station="{stations[-1]}"]')
            assert page.input_value("#f-station") == stations[-1]
            page.fill("#f-order", "web-1")
            page.fill("#f-latest", "300")
            page.click("#f-submit")
            page.wait_for_selector('#result.ok[data-order="web-1"]', timeout=REPLY_MS)

            # Robots move: a robot's drawn position changes between two reads.
            def poses() -> list[tuple[str | None, str | None]]:
                return [(g.get_attribute("data-x"), g.get_attribute("data-y"))
                        for g in page.query_selector_all("g.robot")]
            first = poses()
            page.wait_for_function(
                "(first) => [...document.querySelectorAll('g.robot')].some((g, i) => "
                "first[i] && (g.dataset.x !== first[i][0] || g.dataset.y !== first[i][1]))",
                arg=first, timeout=wall_ms(30.0))
            page.wait_for_selector('#layer-paths polyline', timeout=wall_ms(30.0))
            # The paper's f1 so far grows as they drive (f1-f4 as the run analysis has them).
            page.wait_for_function(
                "() => parseFloat(document.querySelector('[data-kpi=\"f1 length\"] b')"
                ".textContent) > 0", timeout=wall_ms(30.0))
            assert page.query_selector('[data-kpi="f4 smoothness"]') is not None
            page.screenshot(path=str(tmp_path / "moving.png"))
            if os.environ.get(SCREENSHOT_ENV):  # the README's picture: a robot on its way
                page.screenshot(path=os.environ[SCREENSHOT_ENV])

            page.wait_for_selector('tr[data-order="web-1"][data-state="completed"]',
                                   timeout=wall_ms(ORDER_FLEET_S))

            # A cancel from the row: the order shows cancelled (a window far ahead keeps it
            # open long enough to cancel).
            page.fill("#f-station", stations[0])
            page.fill("#f-order", "web-2")
            page.fill("#f-earliest", "900")
            page.fill("#f-latest", "1200")
            page.click("#f-submit")
            page.wait_for_selector('#result.ok[data-order="web-2"]', timeout=REPLY_MS)
            page.click('button.cancel[data-order="web-2"]', timeout=REPLY_MS)
            page.wait_for_selector('tr[data-order="web-2"][data-state="cancelled"]',
                                   timeout=REPLY_MS)

            # An unknown station: the dispatcher's rejection, code and message, on the page.
            page.fill("#f-station", "no-such-station")
            page.fill("#f-order", "web-3")
            page.fill("#f-earliest", "0")
            page.fill("#f-latest", "300")
            page.click("#f-submit")
            page.wait_for_selector('#result.err[data-code="unknown_station"]', timeout=REPLY_MS)
            assert "unknown_station" in page.inner_text("#result")
            page.screenshot(path=str(tmp_path / "dashboard.png"), full_page=True)
        finally:
            browser.close()
    print(f"browser part took {time.monotonic() - t0:.1f} s wall")
    assert proc.poll() is None, "the web server died during the test"
