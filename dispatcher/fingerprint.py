"""What a journal was written for: a digest per part of the fleet config and the map.

A journal restored under another config or map would resume tasks at stations
that no longer exist, or robots that are not there. The dispatcher stores these
digests in a fresh journal and refuses to resume one whose digests differ,
saying which parts do (pure: no files, no bus).
"""

from __future__ import annotations

import hashlib
import json

from schemas.config import FleetConfig, Kinematics, RobotConfig

META_PREFIX = "fingerprint."


def fingerprint(config: FleetConfig, map_payload: bytes) -> dict[str, str]:
    """`{part: digest}` for the parts a resumed journal depends on.

    The map part hashes the map message (grid, roadmap and stations as the fleet
    sees them), so a changed image behind an unchanged map spec is caught too."""
    robots = [_robot(r) for r in config.robots]
    parts: dict[str, object] = {
        "fleet": config.fleet,
        "robots": robots,
        "map": hashlib.sha256(_without_stamp(map_payload)).hexdigest(),
    }
    return {k: hashlib.sha256(json.dumps(v, sort_keys=True).encode()).hexdigest()[:16]
            for k, v in parts.items()}


# Kinematics fields added after journals had fingerprints (issue 20's curves): left out at
# their defaults, so a journal written before them still resumes under the same fleet.
_LATER_KINEMATICS = ("max_curvature", "max_lateral_accel")


def _robot(robot: RobotConfig) -> dict[str, object]:
    out = robot.model_dump(mode="json", include={"robot_id", "footprint", "kinematics"})
    kin = out["kinematics"]
    for name in _LATER_KINEMATICS:
        if kin[name] == Kinematics.model_fields[name].default:
            del kin[name]
    return out


def _without_stamp(map_payload: bytes) -> bytes:
    try:
        doc = json.loads(map_payload)
    except ValueError:
        return map_payload
    if isinstance(doc, dict):
        doc.pop("stamp", None)
    return json.dumps(doc, sort_keys=True).encode()


def differences(stored: dict[str, str], now: dict[str, str]) -> list[str]:
    """The parts whose digest differs; parts the journal never stored are not compared."""
    return [k for k, v in now.items() if k in stored and stored[k] != v]


def as_meta(fp: dict[str, str]) -> dict[str, str]:
    return {META_PREFIX + k: v for k, v in fp.items()}


def from_meta(meta: dict[str, str]) -> dict[str, str]:
    return {k[len(META_PREFIX):]: v for k, v in meta.items() if k.startswith(META_PREFIX)}


__all__ = ["as_meta", "differences", "fingerprint", "from_meta"]
