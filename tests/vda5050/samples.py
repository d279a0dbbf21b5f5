"""Sample messages built from the spec's examples and field tables (VDA 5050 2.1.0),
sample plans, and junk JSON for the property tests."""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from datetime import UTC, datetime
from typing import Any

from hypothesis import strategies as st

from schemas.orders import TimeWindow
from schemas.robot import Plan, PlanTask, Waypoint
from vda5050.order_map import OrderSettings

HEAD = {"headerId": 7, "timestamp": "2017-04-15T11:40:03.12Z", "version": "2.1.0",
        "manufacturer": "KIT", "serialNumber": "0001"}  # 6.3's example topic uagv/v2/KIT/0001


def _node(nid: str, seq: int, released: bool, x: float, actions: list[Any] | None = None
          ) -> dict[str, Any]:
    return {"nodeId": nid, "sequenceId": seq, "released": released,
            "nodePosition": {"x": x, "y": 1.0, "theta": 0.0, "allowedDeviationXY": 0.1,
                             "allowedDeviationTheta": 0.2, "mapId": "floor1"},
            "actions": actions or []}


def _edge(eid: str, seq: int, released: bool, a: str, b: str) -> dict[str, Any]:
    return {"edgeId": eid, "sequenceId": seq, "released": released, "startNodeId": a,
            "endNodeId": b, "actions": []}


def order() -> dict[str, Any]:
    """Figure 5: base f, d, g (e1, e3), horizon b, h (e8, e9); a pick on g (7.2's parameters)."""
    pick = {"actionType": "pick", "actionId": "a-pick-1", "blockingType": "HARD",
            "actionParameters": [{"key": "stationType", "value": "floor"},
                                 {"key": "weight", "value": 8.5},
                                 {"key": "loadType", "value": "pallet_eu"}]}
    nodes = [_node("f", 0, True, 0.0), _node("d", 2, True, 1.0), _node("g", 4, True, 2.0, [pick]),
             _node("b", 6, False, 3.0), _node("h", 8, False, 4.0)]
    edges = [_edge("e1", 1, True, "f", "d"), _edge("e3", 3, True, "d", "g"),
             _edge("e8", 5, False, "g", "b"), _edge("e9", 7, False, "b", "h")]
    edges[1].update({"maxSpeed": 1.2, "orientation": 3.14159, "orientationType": "TANGENTIAL",
                     "rotationAllowed": False, "length": 1.0,
                     "trajectory": {"degree": 1, "knotVector": [0, 0, 1, 1],
                                    "controlPoints": [{"x": 1.0, "y": 1.0},
                                                      {"x": 2.0, "y": 1.0, "weight": 1.0}]},
                     "corridor": {"leftWidth": 0.5, "rightWidth": 0.5,
                                  "corridorRefPoint": "KINEMATICCENTER"}})
    return {**HEAD, "orderId": "1234", "orderUpdateId": 0, "nodes": nodes, "edges": edges}


def order_update() -> dict[str, Any]:
    """Figure 6: the update stitched at g; b and h now released, i the new horizon."""
    nodes = [_node("g", 4, True, 2.0), _node("b", 6, True, 3.0), _node("h", 8, True, 4.0),
             _node("i", 10, False, 5.0)]
    edges = [_edge("e8", 5, True, "g", "b"), _edge("e9", 7, True, "b", "h"),
             _edge("e10", 9, False, "h", "i")]
    return {**HEAD, "headerId": 8, "orderId": "1234", "orderUpdateId": 1, "nodes": nodes,
            "edges": edges}


def instant_actions() -> dict[str, Any]:
    return {**HEAD, "actions": [
        {"actionType": "startPause", "actionId": "p1", "blockingType": "HARD"},
        {"actionType": "initPosition", "actionId": "i1", "blockingType": "HARD",
         "actionParameters": [{"key": "x", "value": 1.5}, {"key": "y", "value": 2.0},
                              {"key": "theta", "value": 0.0}, {"key": "mapId", "value": "m"},
                              {"key": "lastNodeId", "value": "n1"}]}]}


def state() -> dict[str, Any]:
    """Every field of 6.10.6, mid-order: at g, driving on to b, the pick finished."""
    return {
        **HEAD,
        "maps": [{"mapId": "floor1", "mapVersion": "3", "mapStatus": "ENABLED"}],
        "orderId": "1234", "orderUpdateId": 1, "zoneSetId": "z1",
        "lastNodeId": "g", "lastNodeSequenceId": 4, "driving": True, "paused": False,
        "newBaseRequest": False, "distanceSinceLastNode": 0.4, "operatingMode": "AUTOMATIC",
        "nodeStates": [{"nodeId": "b", "sequenceId": 6, "released": True,
                        "nodePosition": {"x": 3.0, "y": 1.0, "theta": 0.0, "mapId": "floor1"}}],
        "edgeStates": [{"edgeId": "e8", "sequenceId": 5, "released": True}],
        "agvPosition": {"x": 2.4, "y": 1.0, "theta": 0.1, "mapId": "floor1",
                        "positionInitialized": True, "localizationScore": 0.9,
                        "deviationRange": 0.05},
        "velocity": {"vx": 0.6, "vy": 0.8, "omega": 0.0},
        "loads": [{"loadId": "L7", "loadType": "EPAL", "loadPosition": "front",
                   "boundingBoxReference": {"x": 0.0, "y": 0.0, "z": 0.1, "theta": 0.0},
                   "loadDimensions": {"length": 1.2, "width": 0.8, "height": 1.0},
                   "weight": 120.0}],
        "actionStates": [{"actionId": "a-pick-1", "actionType": "pick",
                          "actionStatus": "FINISHED", "resultDescription": "L7"}],
        "batteryState": {"batteryCharge": 80.0, "batteryVoltage": 48.1, "batteryHealth": 97,
                         "charging": False, "reach": 12000},
        "errors": [{"errorType": "noOrderToCancel", "errorLevel": "WARNING",
                    "errorReferences": [{"referenceKey": "actionId", "referenceValue": "c1"}],
                    "errorDescription": "no order", "errorHint": "none"}],
        "information": [{"infoType": "battery", "infoLevel": "INFO", "infoDescription": "ok",
                         "infoReferences": [{"referenceKey": "headerId",
                                             "referenceValue": "7"}]}],
        "safetyState": {"eStop": "NONE", "fieldViolation": False},
    }


def connection(state: str = "ONLINE") -> dict[str, Any]:
    return {**HEAD, "connectionState": state}


def factsheet() -> dict[str, Any]:
    """A differential-drive carrier 0.6 x 0.4 m, 1 m/s; every action the bridge uses."""
    return {
        **HEAD,
        "typeSpecification": {"seriesName": "ant", "agvKinematic": "DIFF", "agvClass": "CARRIER",
                              "maxLoadMass": 50, "localizationTypes": ["NATURAL"],
                              "navigationTypes": ["AUTONOMOUS"]},
        "physicalParameters": {"speedMin": 0.01, "speedMax": 1.0, "angularSpeedMax": 1.6,
                               "accelerationMax": 1.0, "decelerationMax": 1.0,
                               "heightMin": 0.2, "heightMax": 0.4, "width": 0.4,
                               "length": 0.6},
        "protocolLimits": {"maxStringLens": {"msgLen": 100000}, "maxArrayLens": {
            "order.nodes": 200}, "timing": {"minOrderInterval": 0.1, "minStateInterval": 0.1}},
        "protocolFeatures": {
            "optionalParameters": [
                {"parameter": p, "support": "SUPPORTED"} for p in (
                    "order.nodes.nodePosition", "order.nodes.nodePosition.theta",
                    "order.nodes.nodePosition.allowedDeviationXY",
                    "order.nodes.nodePosition.allowedDeviationTheta",
                    "order.edges.orientation", "order.edges.orientationType")],
            "agvActions": [
                # No blockingTypes: factsheet.schema puts its enum on the array itself,
                # so no list passes (our model takes one).
                {"actionType": "pick", "actionScopes": ["NODE"],
                 "actionParameters": [{"key": "stationType", "valueDataType": "STRING"},
                                      {"key": "loadType", "valueDataType": "STRING"}]},
                {"actionType": "drop", "actionScopes": ["NODE"]},
                {"actionType": "cancelOrder", "actionScopes": ["INSTANT"]},
                {"actionType": "startPause", "actionScopes": ["INSTANT"]},
                {"actionType": "stopPause", "actionScopes": ["INSTANT"]}]},
        "agvGeometry": {"envelopes2d": [{"set": "mechanical", "polygonPoints": [
            {"x": -0.3, "y": -0.2}, {"x": 0.3, "y": -0.2}, {"x": 0.3, "y": 0.2},
            {"x": -0.3, "y": 0.2}]}],
            "wheelDefinitions": [{"type": "DRIVE", "isActiveDriven": True,
                                  "isActiveSteered": False, "position": {"x": 0, "y": 0.2},
                                  "diameter": 0.1, "width": 0.03}]},
        "loadSpecification": {"loadPositions": ["top"]},
    }


def deep(d: dict[str, Any]) -> dict[str, Any]:
    return copy.deepcopy(d)


ALL = {"order": order, "instantActions": instant_actions, "state": state,
       "connection": connection, "factsheet": factsheet}


NOW = datetime(2026, 12, 21, 18, 0, tzinfo=UTC)
SETTINGS = OrderSettings(map_id="warehouse")

Point = tuple[float, float, float]  # x, y, hold seconds (0: pass through)


def make_plan(points: Sequence[Point], tasks: Sequence[tuple[str, str, int]] = (),
              revision: int = 0, reverse: Sequence[int] = (), t0: float = 0.0) -> Plan:
    """Waypoints 1 s apart; a point with a hold gets a second waypoint `hold` s later."""
    wps: list[Waypoint] = []
    t = t0
    for i, (x, y, hold) in enumerate(points):
        heading = 0.0 if i == 0 else math.atan2(y - points[i - 1][1], x - points[i - 1][0])
        wps.append(Waypoint(x=x, y=y, theta=heading, t=t, reverse=i in reverse))
        if hold:
            t += hold
            wps.append(Waypoint(x=x, y=y, theta=heading, t=t))
        t += 1.0
    plan_tasks = [PlanTask(task_id=tid, order_id=oid, waypoint_index=wi,
                           window=TimeWindow(earliest=0, latest=1000), service_time=2.0)
                  for oid, tid, wi in tasks]
    return Plan(robot_id="r1", plan_id="r1.inc7", revision=revision, waypoints=wps,
                tasks=plan_tasks)


def line(n: int, hold_at: Sequence[int] = (), y: float = 0.0) -> list[Point]:
    return [(0.5 * i, y, 3.0 if i in hold_at else 0.0) for i in range(n)]


JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner,
                                                                  max_size=4),
    max_leaves=20)


def mutate(doc: Any, path: list[Any], value: Any) -> Any:
    """`doc` with the value at the first reachable step of `path` replaced."""
    if not path or not isinstance(doc, dict | list) or not doc:
        return value
    key = path[0] % len(doc) if isinstance(doc, list) else sorted(doc)[path[0] % len(doc)]
    out = list(doc) if isinstance(doc, list) else dict(doc)
    out[key] = mutate(doc[key], path[1:], value)
    return out
