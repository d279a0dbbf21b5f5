"""Fingerprint the motion model's outputs, to prove a refactor left them bit for bit alone.

    python benchmarks/motion_identity.py record before.npz
    python benchmarks/motion_identity.py record after.npz
    python benchmarks/motion_identity.py compare before.npz after.npz

Records, as float64 arrays: the leg tables (time, travel, f1/f3/turned/f4, every leg's
polyline and time) on the paper map and a second warehouse; planner.motion's profile
and time_path on sample runs; the simulated agent's poses at many times along several
plans (including braking, reversing and a start while moving); and planner.metrics on
sample paths (U-turns included). `compare` prints, per table, "identical" or the
largest absolute difference.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from schemas.config import Kinematics  # noqa: E402

KINS = (Kinematics(), Kinematics(max_speed=1.5, max_accel=0.7, max_decel=1.3, rotation_rate=1.1))


def _tables() -> dict[str, np.ndarray]:
    from benchmarks.fleet_load import paper_roadmap
    from planner.legs import build_leg_table, compute_legs, endpoint_for_pose, endpoint_for_station
    from planner.mapgen import generate_warehouse
    from planner.roadmap import build_roadmap
    from schemas.config import Footprint
    from schemas.mapspec import RoadmapSpec, WarehouseMapSpec

    other = build_roadmap(generate_warehouse(WarehouseMapSpec(stations_per_shelf=3)),
                          Footprint(), RoadmapSpec())
    out: dict[str, np.ndarray] = {}
    for name, rm in (("paper", paper_roadmap()), ("shelf3", other)):
        names = sorted(rm.stations)[::2][:14]
        rng = np.random.default_rng(7)
        poses = []
        for k in range(6):
            x, y = rm.positions[int(rng.integers(rm.node_count))]
            off = (0.0, 0.0) if k % 3 == 0 else tuple(rng.uniform(-0.08, 0.08, 2))
            poses.append(endpoint_for_pose(rm, x + off[0], y + off[1],
                                           float(rng.uniform(-math.pi, math.pi))))
        stations = [endpoint_for_station(rm, s) for s in names]
        for ki, kin in enumerate(KINS):
            tab = build_leg_table(rm, poses + stations + stations[:2], kin, math.pi / 8)
            key = f"legs/{name}/k{ki}"
            for f in ("time", "travel", "length", "turns", "turned", "f4"):
                out[f"{key}/{f}"] = np.asarray(getattr(tab, f), dtype=float)
            after = sorted(tab.after.items())
            out[f"{key}/after"] = np.asarray([[i, j, h, leg.time, leg.length, leg.f4]
                                              for (i, j, h), leg in after], dtype=float)
            xy = [tab.leg(i, j) for i in range(len(tab.endpoints))
                  for j in range(len(tab.endpoints))]
            out[f"{key}/polylines"] = np.concatenate(
                [np.append(leg.xy.ravel(), leg.time) for leg in xy if leg is not None])
            legs = compute_legs(rm, poses, stations, kin, math.pi / 8)
            out[f"{key}/pose_legs"] = np.asarray(
                [[leg.time, leg.length, leg.turns, leg.turned, leg.f4, leg.metrics.f4,
                  leg.metrics.curvature_std] for row in legs for leg in row if leg is not None])
    return out


def _motion() -> dict[str, np.ndarray]:
    from planner import motion

    out: dict[str, np.ndarray] = {}
    lengths = np.concatenate([np.linspace(0.0, 3.0, 61), [0.2, 0.5, 1.0, 7.3, 40.0]])
    for ki, kin in enumerate(KINS):
        rows = []
        for length in lengths:
            total = motion.run_time(float(length), kin)
            for f in np.linspace(-0.1, 1.1, 25):
                s, v = motion.distance_at_time(f * total, float(length), kin)
                rows.append([length, total, s, v,
                             motion.time_at_distance(f * float(length), float(length), kin)])
        out[f"motion/profile/k{ki}"] = np.asarray(rows)
        ang = np.linspace(-7.0, 7.0, 281)
        out[f"motion/rotation/k{ki}"] = np.asarray([motion.rotation_time(a, kin) for a in ang])
        for pi, path in enumerate(_paths()):
            tp = motion.time_path(path, 0.3, 5.0, kin, allow_reverse=pi % 2 == 1)
            out[f"motion/time_path/k{ki}/{pi}"] = np.asarray(
                [[p.x, p.y, p.theta, p.t, p.reverse] for p in tp])
    ang = np.concatenate([np.linspace(-10.0, 10.0, 2001), [math.pi, -math.pi, 3 * math.pi]])
    out["motion/wrap"] = np.asarray([motion.wrap_angle(float(a)) for a in ang])
    return out


def _paths() -> list[np.ndarray]:
    return [
        np.array([(1.0, 1.0), (3.0, 1.0), (5.0, 1.0), (5.0, 4.0), (2.0, 4.0)]),
        np.array([(0.0, 0.0), (1.0, 0.0), (1.0, 0.0), (0.0, 0.0), (0.0, 2.0), (0.3, 2.3)]),
        np.array([(0.0, 0.0), (0.1, 0.1), (0.2, 0.2), (2.0, 2.0), (2.0, 0.5), (2.0, 2.0)]),
        np.array([(x * 0.1, 0.05 * math.sin(x)) for x in range(60)]),
    ]


def _agent() -> dict[str, np.ndarray]:
    from robot_agent.kinematics import MotionState, RunProfile, advance, predict
    from tests.robot_agent.helpers import timed_plan

    out: dict[str, np.ndarray] = {}
    for ki, kin in enumerate(KINS):
        rows = []
        for length in (0.0, 0.05, 0.4, 1.0, 2.5, 9.0):
            for v0 in (0.0, 0.3, 0.9, 1.4):
                prof = RunProfile.build(length, v0, kin)
                rows.append([length, v0, prof.duration, prof.peak, prof.decel])
                for f in np.linspace(-0.1, 1.1, 25):
                    rows.append([length, v0, *prof.at(f * prof.duration), 0.0])
        out[f"agent/profile/k{ki}"] = np.asarray(rows)
        for pi, path in enumerate(_paths()):
            plan = timed_plan("r1", [tuple(p) for p in path], 0.3, 2.0, kin,
                              holds={1: 1.5}, tasks=[(len(path) - 1, 0.0, 2.0)])
            for vi, (v, th) in enumerate(((0.0, 0.3), (0.6, 0.3), (0.6, 2.5))):
                st = MotionState.idle(float(path[0][0]) - 0.2, float(path[0][1]), th, 1.0)
                st = MotionState.adopt(plan, type(st)(**{**st.__dict__, "speed": v}), 1.0, kin)
                times = list(np.arange(1.0, plan.waypoints[-1].t + 6.0, 0.037))
                out[f"agent/predict/k{ki}/{pi}/{vi}"] = np.asarray(predict(st, times, kin))
                rows = []
                s = st
                for k, t in enumerate(times):
                    gate = "brake" if 40 <= k < 70 else "freeze" if 90 <= k < 100 else "go"
                    s, _ = advance(s, t, kin, gate)  # type: ignore[arg-type]
                    rows.append([s.x, s.y, s.theta, s.speed, s.waypoint_index])
                out[f"agent/advance/k{ki}/{pi}/{vi}"] = np.asarray(rows)
    return out


def _metrics() -> dict[str, np.ndarray]:
    from planner.metrics import (
        TRAJECTORY_STEP,
        angle_between,
        fleet_metrics,
        path_metrics,
        turning_angles,
    )

    out: dict[str, np.ndarray] = {}
    paths = _paths() + [np.array([(0.0, 0.0), (1.0, 0.0), (0.0, 0.0), (0.0, 1.0), (0.0, 0.0),
                                  (1.0, 1.0), (1.0, 0.0)])]
    for pi, p in enumerate(paths):
        for step in (1e-6, TRAJECTORY_STEP):
            m = path_metrics(p, math.pi / 8, step)
            out[f"metrics/path/{pi}/{step}"] = np.asarray(
                [m.length, m.turns, m.turning_rad, m.mean_turn_rad, m.f4, m.curvature_std,
                 m.n_points])
            out[f"metrics/turning/{pi}/{step}"] = turning_angles(p, step)
    f = fleet_metrics(paths, [], math.pi / 8)
    out["metrics/fleet"] = np.asarray([f.length, f.turns, f.turning_rad, f.mean_turn_rad, f.f4,
                                       f.curvature_std])
    ang = np.linspace(-9.0, 9.0, 361)
    out["metrics/angle_between"] = np.asarray([angle_between(float(a), 0.4) for a in ang])
    return out


def record(path: str) -> None:
    data = {**_tables(), **_motion(), **_agent(), **_metrics()}
    np.savez(path, **data)  # type: ignore[arg-type]  # numpy's stub types allow_pickle only
    print(f"{len(data)} arrays -> {path}")


def compare(a_path: str, b_path: str) -> int:
    a, b = np.load(a_path), np.load(b_path)
    bad = 0
    for key in sorted(set(a.files) | set(b.files)):
        if key not in a.files or key not in b.files:
            print(f"{key}: only in {'after' if key in b.files else 'before'}")
            bad += 1
        elif a[key].shape != b[key].shape:
            print(f"{key}: shape {a[key].shape} -> {b[key].shape}")
            bad += 1
        elif a[key].tobytes() != b[key].tobytes():
            fin = np.isfinite(a[key]) & np.isfinite(b[key])
            diff = float(np.max(np.abs(a[key][fin] - b[key][fin]), initial=0.0))
            same_inf = bool(np.array_equal(np.isfinite(a[key]), np.isfinite(b[key])))
            print(f"{key}: differs, max abs {diff:.3e}" + ("" if same_inf else ", inf differs"))
            bad += 1
    print(f"{len(a.files)} arrays: {'identical' if bad == 0 else f'{bad} differ'}")
    return 1 if bad else 0


if __name__ == "__main__":
    if sys.argv[1] == "record":
        record(sys.argv[2])
    else:
        sys.exit(compare(sys.argv[2], sys.argv[3]))
