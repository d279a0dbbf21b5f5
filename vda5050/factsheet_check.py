"""A factsheet (6.15) against our `RobotConfig`: what the AGV cannot do that we plan with.

A mismatch is a promise of the config the AGV does not keep: we plan faster, with
harder acceleration or quicker turns than its physicalParameters allow, reserve a
smaller outline than its size or envelopes, use actions or optional order fields
(`order_map.OPTIONAL_FIELDS`) it does not list, or it cannot turn in place. A config
more cautious than the AGV is no mismatch.
"""

from __future__ import annotations

import math
from collections.abc import Collection
from dataclasses import dataclass

from schemas.config import Footprint, Kinematics, RobotConfig
from vda5050.instant_map import CANCEL_ORDER, START_PAUSE, STOP_PAUSE
from vda5050.messages.factsheet import ActionScope, AgvKinematic, Factsheet, PolygonPoint
from vda5050.order_map import DROP, OPTIONAL_FIELDS, PICK

REQUIRED_ACTIONS = ((PICK, ActionScope.NODE), (DROP, ActionScope.NODE),
                    (CANCEL_ORDER, ActionScope.INSTANT), (START_PAUSE, ActionScope.INSTANT),
                    (STOP_PAUSE, ActionScope.INSTANT))


@dataclass(frozen=True)
class Mismatch:
    """`field` of the factsheet; `ours` what the fleet plans with, `theirs` the AGV's
    value; `text` the whole reason in one phrase, for a log line."""

    field: str
    ours: str
    theirs: str
    text: str = ""

    def __str__(self) -> str:
        return self.text or f"{self.field} {self.theirs}, the fleet's {self.ours}"


def _outline(fp: Footprint) -> str:
    if fp.shape == "circle":
        return f"circle r={fp.radius:g} m"
    return f"rectangle {fp.length:g} x {fp.width:g} m"


def _outside(fp: Footprint, points: list[PolygonPoint], tol: float) -> bool:
    if fp.shape == "circle":
        return any(math.hypot(p.x, p.y) > fp.radius * (1 + tol) for p in points)
    return any(abs(p.x) > fp.length / 2 * (1 + tol) or abs(p.y) > fp.width / 2 * (1 + tol)
               for p in points)


def _motion(sheet: Factsheet, kin: Kinematics, tolerance: float) -> list[Mismatch]:
    out: list[Mismatch] = []
    if sheet.typeSpecification.agvKinematic is AgvKinematic.THREEWHEEL:
        ours_k, theirs_k = "turns in place (DIFF or OMNI)", AgvKinematic.THREEWHEEL.value
        out.append(Mismatch("typeSpecification.agvKinematic", ours_k, theirs_k,
                            f"typeSpecification.agvKinematic {theirs_k} cannot turn in place "
                            "as the fleet plans (DIFF or OMNI)"))
    phys = sheet.physicalParameters
    limits = [("physicalParameters.speedMax", kin.max_speed, phys.speedMax, "m/s"),
              ("physicalParameters.accelerationMax", kin.max_accel, phys.accelerationMax,
               "m/s^2"),
              ("physicalParameters.decelerationMax", kin.max_decel, phys.decelerationMax,
               "m/s^2")]
    if phys.angularSpeedMax is not None:
        limits.append(("physicalParameters.angularSpeedMax", kin.rotation_rate,
                       phys.angularSpeedMax, "rad/s"))
    for name, ours, theirs, unit in limits:
        if ours > theirs * (1 + tolerance):
            out.append(Mismatch(name, f"{ours:g} {unit}", f"{theirs:g} {unit}",
                                f"{name} {theirs:g} {unit} below the fleet's {ours:g} {unit}"))
    return out


def _outlines(sheet: Factsheet, fp: Footprint, tolerance: float,
              envelope_sets: Collection[str] | None) -> list[Mismatch]:
    out: list[Mismatch] = []
    phys = sheet.physicalParameters
    size = [PolygonPoint(x=sx * phys.length / 2, y=sy * phys.width / 2)
            for sx in (-1, 1) for sy in (-1, 1)]
    if _outside(fp, size, tolerance):
        theirs = f"{phys.length:g} x {phys.width:g} m"
        out.append(Mismatch("physicalParameters.length/width", _outline(fp), theirs,
                            f"physicalParameters.length/width {theirs} outside the fleet's "
                            f"footprint {_outline(fp)}"))
    geometry = sheet.agvGeometry
    for env in (geometry.envelopes2d or []) if geometry else []:
        if envelope_sets is not None and env.set not in envelope_sets:
            continue
        if _outside(fp, env.polygonPoints, tolerance):
            xs = [abs(p.x) for p in env.polygonPoints] or [0.0]
            ys = [abs(p.y) for p in env.polygonPoints] or [0.0]
            name = f"agvGeometry.envelopes2d[{env.set}]"
            reach = f"reaches |x| {max(xs):g} m, |y| {max(ys):g} m"
            out.append(Mismatch(name, _outline(fp), reach,
                                f"{name} {reach}, outside the fleet's footprint "
                                f"{_outline(fp)}"))
    return out


def _features(sheet: Factsheet) -> list[Mismatch]:
    features = sheet.protocolFeatures
    if features is None:
        return [Mismatch("protocolFeatures", "needed: actions and optional fields", "absent",
                         "protocolFeatures absent: the fleet needs its agvActions and "
                         "optionalParameters")]
    out: list[Mismatch] = []
    scopes = {a.actionType: set(a.actionScopes) for a in features.agvActions}
    for action, scope in REQUIRED_ACTIONS:
        if scope not in scopes.get(action, set()):
            out.append(Mismatch("protocolFeatures.agvActions", f"{action} ({scope.value})",
                                "not listed", f"protocolFeatures.agvActions lacks {action} "
                                f"({scope.value}), which the fleet sends"))
    listed = {p.parameter for p in features.optionalParameters}
    for param in OPTIONAL_FIELDS:
        if param not in listed:
            out.append(Mismatch("protocolFeatures.optionalParameters", f"{param} sent",
                                "not listed", f"protocolFeatures.optionalParameters lacks "
                                f"{param}, which the fleet sends"))
    return out


def check_factsheet(sheet: Factsheet, robot: RobotConfig, tolerance: float = 0.01,
                    envelope_sets: Collection[str] | None = None) -> list[Mismatch]:
    """Every mismatch between `sheet` and `robot`; empty when the AGV fits the config.

    `tolerance` is relative. `envelope_sets`: the envelopes2d sets that must fit the
    footprint (the mechanical outlines); None: every set.
    """
    return (_motion(sheet, robot.kinematics, tolerance)
            + _outlines(sheet, robot.footprint, tolerance, envelope_sets) + _features(sheet))


__all__ = ["REQUIRED_ACTIONS", "Mismatch", "check_factsheet"]
