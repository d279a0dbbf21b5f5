"""A factsheet against the robot's config: mismatches (field, ours, theirs)."""

from __future__ import annotations

import json
from typing import Any

from schemas.config import Footprint, Kinematics, RobotConfig
from tests.vda5050 import samples
from vda5050.factsheet_check import check_factsheet
from vda5050.messages import Factsheet


def _sheet(**phys: Any) -> Factsheet:
    doc = samples.factsheet()
    doc["physicalParameters"].update(phys)
    return Factsheet.from_bytes(json.dumps(doc).encode())


ROBOT = RobotConfig(robot_id="r1", start="dock1",
                    kinematics=Kinematics(max_speed=1.0, max_accel=1.0, max_decel=1.0,
                                          rotation_rate=1.5),
                    footprint=Footprint(length=0.6, width=0.4))


def test_a_factsheet_that_fits_has_no_mismatch() -> None:
    assert check_factsheet(_sheet(), ROBOT) == []
    assert check_factsheet(_sheet(speedMax=2.0, width=0.3), ROBOT) == []  # we are cautious


def test_factsheet_mismatches_name_field_ours_and_theirs() -> None:
    found = check_factsheet(_sheet(speedMax=0.5, accelerationMax=0.5, angularSpeedMax=1.0,
                                   length=0.9), ROBOT)
    assert [(m.field, m.ours, m.theirs) for m in found] == [
        ("physicalParameters.speedMax", "1 m/s", "0.5 m/s"),
        ("physicalParameters.accelerationMax", "1 m/s^2", "0.5 m/s^2"),
        ("physicalParameters.angularSpeedMax", "1.5 rad/s", "1 rad/s"),
        ("physicalParameters.length/width", "rectangle 0.6 x 0.4 m", "0.9 x 0.4 m"),
    ]


def test_envelopes_kinematics_actions_and_optional_fields_are_checked() -> None:
    doc = samples.factsheet()
    doc["typeSpecification"]["agvKinematic"] = "THREEWHEEL"
    doc["agvGeometry"]["envelopes2d"].append(
        {"set": "safety", "polygonPoints": [{"x": 1.5, "y": 0.0}, {"x": 0, "y": 0.5},
                                            {"x": 0, "y": -0.5}]})
    doc["protocolFeatures"]["agvActions"] = doc["protocolFeatures"]["agvActions"][:1]
    doc["protocolFeatures"]["optionalParameters"].pop()
    sheet = Factsheet.from_bytes(json.dumps(doc).encode())
    fields = [m.field for m in check_factsheet(sheet, ROBOT)]
    assert fields == ["typeSpecification.agvKinematic", "agvGeometry.envelopes2d[safety]"] + [
        "protocolFeatures.agvActions"] * 4 + ["protocolFeatures.optionalParameters"]
    assert "agvGeometry.envelopes2d[safety]" not in [
        m.field for m in check_factsheet(sheet, ROBOT, envelope_sets={"mechanical"})]


def test_a_circle_footprint_must_hold_the_agv() -> None:
    round_robot = ROBOT.model_copy(update={"footprint": Footprint(shape="circle", radius=0.3)})
    found = check_factsheet(_sheet(), round_robot)
    assert "physicalParameters.length/width" in [m.field for m in found]  # 0.36 m corners
    big = ROBOT.model_copy(update={"footprint": Footprint(shape="circle", radius=0.4)})
    assert check_factsheet(_sheet(), big) == []
