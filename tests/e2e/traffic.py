"""Traffic scenarios end to end: small grid maps, robots sent to their parks, MCAP checks.

A scenario is a MovingAI map drawn from free rectangles, robots that start in
each other's way and park somewhere else, and optionally orders. The fleet is
real (router, recorder, dispatcher, one agent per robot); the verdict comes from
the recorded MCAP: every robot ends where it must, and no two footprints ever
overlapped (separating axes on interpolated poses, not the fcl the robots use).
"""

from __future__ import annotations

import bisect
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fleetlog.reader import RunReader
from schemas.config import (
    AcoConfig,
    DispatcherConfig,
    FleetConfig,
    PlannerConfig,
    RobotConfig,
)
from schemas.mapspec import MovingAiMapSpec, StationSpec
from schemas.robot import Pose2D, RobotMode, RobotState
from tests.reliability.harness import FLEET, Fleet
from tests.robot_agent.geometry import footprints_overlap

RES = 0.25  # m per map cell
AT_PARK_M = 0.05

Rect = tuple[float, float, float, float]  # free area x0, y0, x1, y1 in metres


def write_grid_map(path: Path, width: float, height: float, free: Sequence[Rect]) -> Path:
    """A MovingAI map `width` x `height` m, blocked but for the `free` rectangles."""
    occ = np.ones((round(height / RES), round(width / RES)), dtype=bool)
    for x0, y0, x1, y1 in free:
        occ[round(y0 / RES):round(y1 / RES), round(x0 / RES):round(x1 / RES)] = False
    rows = ["".join("@" if c else "." for c in occ[k]) for k in range(occ.shape[0] - 1, -1, -1)]
    path.write_text(f"type octile\nheight {occ.shape[0]}\nwidth {occ.shape[1]}\nmap\n"
                    + "\n".join(rows) + "\n")
    return path


def pose(x: float, y: float, theta: float = 0.0) -> Pose2D:
    return Pose2D(x=x, y=y, theta=theta)


def scenario_config(map_path: Path, robots: Sequence[RobotConfig], speed: float,
                    stations: Sequence[StationSpec] = ()) -> FleetConfig:
    return FleetConfig(
        fleet=FLEET, speed=speed,
        map=MovingAiMapSpec(path=str(map_path), resolution=RES, stations=list(stations)),
        robots=list(robots),
        planner=PlannerConfig(aco=AcoConfig(time_limit_s=0.1, no_improvement=50)),
        dispatcher=DispatcherConfig(planning_tick_s=0.1, behind_threshold_s=4.0))


def parks_of(cfg: FleetConfig) -> dict[str, Pose2D]:
    """Each robot's park as the dispatcher resolves it (a dock name becomes its node)."""
    from dispatcher.service import robot_parks
    from planner.maps import load_map
    from planner.roadmap import build_roadmap

    widest = max((r.footprint for r in cfg.robots), key=lambda fp: fp.bounding_radius)
    return robot_parks(cfg, build_roadmap(load_map(cfg.map), widest, cfg.roadmap))


def all_parked(f: Fleet, parks: dict[str, Pose2D]) -> bool:
    """Every robot reports standing still at its park with its plan finished."""
    with f.watch.lock:
        states = {rid: st for rid, (_, st) in f.watch.states.items()}
    for rid, park in parks.items():
        st = states.get(rid)
        if st is None or st.mode != RobotMode.IDLE:
            return False
        if math.hypot(st.pose.x - park.x, st.pose.y - park.y) > AT_PARK_M:
            return False
    return True


def wait_parked(f: Fleet, cfg: FleetConfig, fleet_s: float,
                order_ids: Sequence[str] = ()) -> float:
    """Wait until the orders are final and `all_parked`, for at most `fleet_s` of fleet
    time; the fleet time taken."""
    t0 = f.fleet_time()
    parks = parks_of(cfg)
    while not (f.watch.final(list(order_ids)) and all_parked(f, parks)):
        if f.fleet_time() - t0 > fleet_s:
            raise AssertionError(f"robots not all parked after {fleet_s:g} fleet s:\n"
                                 + describe(f))
        time.sleep(0.1)
    return f.fleet_time() - t0


def describe(f: Fleet) -> str:
    with f.watch.lock:
        states = [st for _, st in f.watch.states.values()]
    return "\n".join(f"  {s.robot_id}: {s.mode.value} at ({s.pose.x:.2f}, {s.pose.y:.2f})"
                     for s in sorted(states, key=lambda s: s.robot_id))


@dataclass(frozen=True)
class Separation:
    checks: int
    closest_m: float
    overlaps: tuple[str, ...]


def recorded_states(run: Path) -> dict[str, list[RobotState]]:
    out: dict[str, list[RobotState]] = {}
    with RunReader(run) as r:
        for e in r.entries("antfleet/*/robots/*/state"):
            st = e.model()
            if isinstance(st, RobotState):
                out.setdefault(st.robot_id, []).append(st)
    for states in out.values():
        states.sort(key=lambda s: s.stamp)
    return out


def pose_at(states: Sequence[RobotState], t: float,
            stamps: Sequence[float] | None = None) -> tuple[float, float, float] | None:
    """A robot's pose at fleet time `t`, linearly interpolated between its reports (sorted
    by stamp; `stamps`, their stamps, saves building the list on every call).

    The first pair of reports around `t`, found by bisection: a scan per call made the
    eight-robot scenario's check quadratic, minutes of the test under load."""
    stamps = [s.stamp for s in states] if stamps is None else stamps
    k = bisect.bisect_left(stamps, t) - 1  # the last report before t ...
    if k < 0 and stamps and stamps[0] == t:
        k = 0  # ... or the first, when t is its stamp
    if k < 0 or k + 1 >= len(states):
        return None
    a, b = states[k], states[k + 1]
    f = 0.0 if b.stamp == a.stamp else (t - a.stamp) / (b.stamp - a.stamp)
    dth = math.remainder(b.pose.theta - a.pose.theta, 2 * math.pi)
    return (a.pose.x + f * (b.pose.x - a.pose.x), a.pose.y + f * (b.pose.y - a.pose.y),
            a.pose.theta + f * dth)


def separation(run: Path, cfg: FleetConfig) -> Separation:
    """Pairwise footprint checks at every recorded state of either robot of each pair."""
    states = recorded_states(run)
    stamps = {rid: [s.stamp for s in sts] for rid, sts in states.items()}
    checks, closest, bad = 0, math.inf, []
    ids = sorted(states)
    for i, a in enumerate(ids):
        for b in ids[i + 1:]:
            fa, fb = cfg.robot(a).footprint, cfg.robot(b).footprint
            for me, other, fm, fo in ((a, b, fa, fb), (b, a, fb, fa)):
                for s in states[me]:
                    q = pose_at(states[other], s.stamp, stamps[other])
                    if q is None:
                        continue
                    p = (s.pose.x, s.pose.y, s.pose.theta)
                    checks += 1
                    closest = min(closest, math.hypot(p[0] - q[0], p[1] - q[1]))
                    if footprints_overlap(fm, p, fo, q):
                        bad.append(f"{me} at {p} and {other} at {q}, t={s.stamp:.2f}")
    return Separation(checks, closest, tuple(bad))
