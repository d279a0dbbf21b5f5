"""The end-to-end demo: the paper's warehouse, 4 robots, a stream of orders, an MCAP log.

The scenario (which orders, when) is a pure function of a seed; the driver
runs it against real processes over the embedded router.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from antfleet.fleetconf import effective_config, write_config
from antfleet.launcher import FleetProcesses, LaunchPlan, free_tcp_endpoint
from antfleet.readiness import wait_fleet_ready
from dispatcher.client import ClientError, FleetClient, Refused
from schemas.fleet import FleetStatus
from schemas.orders import Order, OrderState, TaskSpec, TimeWindow
from schemas.transport import SessionSettings


@dataclass(frozen=True)
class ScheduledOrder:
    submit_at: float  # fleet seconds after the fleet is ready
    order: Order


def demo_orders(stations: list[str], n_orders: int = 30, seed: int = 7,
                span_s: float = 120.0) -> list[ScheduledOrder]:
    """`n_orders` orders of 1-2 tasks over `span_s` fleet seconds, windows like the paper's.

    Windows open 5-30 s after acceptance (the paper's [5 s, 30 s]) and stay open
    60-150 s, so four robots can serve the stream with some slack.
    """
    rng = np.random.default_rng(seed)
    times = np.sort(rng.uniform(0.0, span_s, n_orders))
    out = []
    for i, t in enumerate(times):
        n_tasks = 1 if rng.random() < 0.7 else 2
        tasks = []
        for k in range(n_tasks):
            earliest = float(rng.uniform(5.0, 30.0))
            latest = earliest + float(rng.uniform(60.0, 150.0))
            tasks.append(TaskSpec(task_id=f"t{k + 1}", station=str(rng.choice(stations)),
                                  window=TimeWindow(earliest=round(earliest, 1),
                                                    latest=round(latest, 1)),
                                  service_time=float(round(rng.uniform(1.0, 4.0), 1))))
        out.append(ScheduledOrder(float(t), Order(order_id=f"demo-{i + 1:02d}", tasks=tasks)))
    return out


@dataclass
class DemoOutcome:
    accepted: int
    rejected: int
    final_states: dict[str, str]
    wall_seconds: float
    mcap: Path
    run_dir: Path


DEMO_SPEED = 10.0  # 4 agents at x10 keep the contract's 10 Hz of fleet time (robot_agent.service)


def run_demo(out_dir: Path, robots: int = 4, speed: float = DEMO_SPEED, n_orders: int = 30,
             seed: int = 7, timeout_s: float = 90.0, log: object = print,
             web: str | None = None, web_allow_submit: bool = False,
             hold: Callable[[], None] | None = None) -> DemoOutcome:
    """Run the demo fleet, stream the orders, wait for them to end, stop cleanly.

    `web`: also serve the dashboard there; `hold`: called once the orders ended,
    before the fleet stops (`demo --web` waits for Ctrl-C in it)."""
    say = log if callable(log) else print
    out_dir.mkdir(parents=True, exist_ok=True)
    cfg = effective_config(None, robots, speed)
    run_dir = out_dir / "run"
    mcap = out_dir / "demo.mcap"
    if mcap.exists():
        mcap.unlink()
    endpoint = free_tcp_endpoint()
    plan = LaunchPlan(config=cfg, config_path=write_config(cfg, run_dir), run_dir=run_dir,
                      endpoint=endpoint, embedded_router=True, record=mcap)
    journal = run_dir / "journal.db"
    for suffix in ("", "-wal", "-shm"):
        Path(f"{journal}{suffix}").unlink(missing_ok=True)
    fleet = FleetProcesses(plan) if web is None else _web_fleet(plan, web, web_allow_submit)
    t0 = time.monotonic()
    say(f"demo: starting router, dispatcher, recorder and {robots} agents on {endpoint} "
        f"(speed x{speed:g}; process logs in {run_dir})")
    fleet.start()
    finals: dict[str, str] = {}
    accepted = rejected = 0
    try:
        with FleetClient(SessionSettings(connect=(endpoint,)), cfg.fleet, timeout=10.0) as cli:
            took = wait_fleet_ready(fleet, status_probe(cli), robots, say, "demo")
            stations = sorted(s.name for s in cli.fleet_map().stations
                              if not s.name.startswith("dock"))
            schedule = demo_orders(stations, n_orders, seed)
            say(f"demo: fleet ready in {took:.0f} s; streaming {len(schedule)} orders over "
                f"{schedule[-1].submit_at:.0f} fleet s")
            if web is not None:
                from antfleet.web.launch import WebFleet

                assert isinstance(fleet, WebFleet)
                say(f"demo: dashboard at {fleet.url()}")
            with cli.watch() as watch:
                start = time.monotonic()
                for item in schedule:
                    delay = start + item.submit_at / speed - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                    try:
                        cli.submit(item.order)
                        accepted += 1
                    except Refused as exc:
                        rejected += 1
                        finals[item.order.order_id] = OrderState.REJECTED.value
                        say(f"demo: {exc}")
                pending = {s.order.order_id for s in schedule} - set(finals)
                deadline = time.monotonic() + timeout_s
                last = time.monotonic()
                while pending and time.monotonic() < deadline:
                    for st in watch.updates(0.5):
                        if st.order_id in pending and st.state.final:
                            finals[st.order_id] = st.state.value
                            pending.discard(st.order_id)
                        break
                    if fleet.died():
                        raise ClientError("a fleet process died: " + ", ".join(
                            f"{c.name} (log {c.log_path})" for c in fleet.died()))
                    if time.monotonic() - last > 5.0:
                        say(f"demo: {len(finals)}/{len(schedule)} orders finished")
                        last = time.monotonic()
                for oid in pending:
                    finals[oid] = "unfinished"
            if hold is not None:
                say(f"demo: {len(finals)} orders ended; the fleet keeps running, Ctrl-C stops it")
                hold()
    finally:
        fleet.stop()
    return DemoOutcome(accepted, rejected, finals, time.monotonic() - t0, mcap, run_dir)


def _web_fleet(plan: LaunchPlan, listen: str, allow_submit: bool) -> FleetProcesses:
    from antfleet.web.launch import WebFleet

    return WebFleet(plan, listen, allow_submit=allow_submit)


def status_probe(cli: FleetClient) -> Callable[[float], FleetStatus | None]:
    """`timeout -> the next fleet status, or None`, for the readiness wait."""

    def probe(timeout: float) -> FleetStatus | None:
        try:
            return cli.fleet_status(timeout=timeout)
        except ClientError:  # no dispatcher yet, or a router restarting under it
            return None

    return probe
