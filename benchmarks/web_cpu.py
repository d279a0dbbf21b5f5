"""The dashboard's CPU with a live fleet and a page open (issue 19's closing figure).

Router, dispatcher, `N` simulated robots publishing state at 10 Hz (fleet_load's load
generator: robots are where their plans say), `antfleet web`, and one headless
Chromium page on it (Debian's `chromium`, as the browser test). One-task orders go
in at 1 per second so robots drive, plans change and the live f1-f4 are worked out.
The web server's CPU (utime + stime from /proc, its children included) is read over
`--seconds` after a warm-up. Target: under 10 % of one core at 20 robots.

    python -m benchmarks.web_cpu [--robots 20] [--seconds 30]
"""

from __future__ import annotations

import argparse
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from benchmarks.common import print_table, write_json
from benchmarks.fleet_load import (
    CLK_TCK,
    KEYS,
    Procs,
    fleet_config,
    paper_roadmap,
    spread_starts,
    tree_ticks,
)
from fleetbus import open_session
from schemas.orders import Order, TaskSpec, TimeWindow
from schemas.transport import SessionSettings

TARGET_CPU_PCT = 10.0  # of one core, at 20 robots
WARMUP_S = 10.0


def _page(url: str, seconds: float) -> Any:
    """A headless Chromium page on `url` (returned to be closed by the caller)."""
    from playwright.sync_api import sync_playwright

    pw = sync_playwright().start()
    path = shutil.which("chromium")
    if path is None:
        raise SystemExit("web_cpu: no chromium (apt-get install -y chromium)")
    browser = pw.chromium.launch(executable_path=path, headless=True)
    page = browser.new_page(viewport={"width": 1400, "height": 1000})
    page.goto(url)
    page.wait_for_selector("g.robot", timeout=seconds * 1000)
    return pw, browser


def measure(n: int, seconds: float) -> dict[str, Any]:
    from tests.procs import endpoint, free_port, spawn, stop, wait_port

    tmp = Path(tempfile.mkdtemp(prefix=f"web-cpu-{n}-"))
    roadmap = paper_roadmap()
    cfg = fleet_config(spread_starts(roadmap, n))
    cfg_path = tmp / "fleet.json"
    cfg_path.write_text(cfg.model_dump_json())
    ids = [r.robot_id for r in cfg.robots]
    port, web_port = free_port(), free_port()
    ep, epoch = endpoint(port), repr(time.time())
    clock = ["--epoch", epoch, "--speed", repr(cfg.speed)]
    procs, rng = Procs(), random.Random(0)
    stations = sorted(roadmap.stations)
    pw = browser = None
    try:
        procs.add("router", spawn(["router", "--listen", ep], tmp / "router.log"))
        wait_port(port)
        procs.add("dispatcher", spawn(["dispatcher", "--config", str(cfg_path), "--connect",
                                       ep, "--journal", str(tmp / "j.db"), *clock],
                                      tmp / "dispatcher.log"))
        procs.add("sim", subprocess.Popen(
            [sys.executable, "-m", "benchmarks.fleet_load", "sim", str(cfg_path), ep, epoch,
             str(tmp / "counts.json"), *ids], stdout=open(tmp / "sim.log", "wb"),  # noqa: SIM115
            stderr=subprocess.STDOUT, cwd=Path(__file__).resolve().parent.parent))
        web = procs.add("web", spawn(["web", "--listen", f"127.0.0.1:{web_port}", "--connect",
                                      ep, "--fleet", cfg.fleet, "--config", str(cfg_path)],
                                     tmp / "web.log"))
        wait_port(web_port, 60.0)
        print(f"web_cpu: {n} robots, page opening ({tmp})", flush=True)
        pw, browser = _page(f"http://127.0.0.1:{web_port}/", 60.0)
        with open_session(SessionSettings(connect=(ep,))) as s:
            def submit(i: int) -> None:
                o = Order(order_id=f"w{i}", tasks=[TaskSpec(
                    task_id="t0", station=rng.choice(stations),
                    window=TimeWindow(earliest=0, latest=3600), service_time=2.0)])
                list(s.get(KEYS.orders_submit(), payload=o.to_bytes(), timeout=10.0))

            i = 0
            t_end = time.monotonic() + WARMUP_S
            while time.monotonic() < t_end:
                submit(i)
                i += 1
                time.sleep(1.0)
            print(f"web_cpu: measuring {seconds:g} s", flush=True)
            ticks0, t0 = tree_ticks(web.pid), time.monotonic()
            while time.monotonic() < t0 + seconds:
                submit(i)
                i += 1
                time.sleep(1.0)
            ticks1, t1 = tree_ticks(web.pid), time.monotonic()
    finally:
        if browser is not None:
            browser.close()
        if pw is not None:
            pw.stop()
        for _, p in reversed(procs.items):
            stop(p, signal.SIGINT)
    cpu = 100.0 * (ticks1 - ticks0) / CLK_TCK / (t1 - t0)
    return {"robots": n, "seconds": round(t1 - t0, 1), "orders": i,
            "web_cpu_pct": round(cpu, 2), "target_pct": TARGET_CPU_PCT,
            "result": "PASS" if cpu < TARGET_CPU_PCT else "MISS"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robots", type=int, default=20)
    ap.add_argument("--seconds", type=float, default=30.0)
    args = ap.parse_args(argv)
    row = measure(args.robots, args.seconds)
    print_table([row], ["robots", "seconds", "orders", "web_cpu_pct", "target_pct", "result"])
    write_json("web_cpu", row)
    return 0


if __name__ == "__main__":
    sys.exit(main())
