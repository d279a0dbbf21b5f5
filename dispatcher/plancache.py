"""What crosses to the planning worker and back: only what the other side lacks or reads.

A planning request holds every robot's current plan (up to 2,500 waypoints each, as
pydantic models), and `ProcessPoolExecutor` pickles it in a feeder thread of the
dispatcher that holds the GIL meanwhile: 10-30 ms a request at 200 robots, up to four
a second, while the loop thread could answer no query (py-spy). A plan once sent never
changes (a new one has a new revision), and most robots drive the same plan from one
run to the next, so the worker keeps the plans of the last request by (robot, plan id,
revision) and the next request names those instead of carrying them.

Both sides keep exactly the plans of the last request: the sender (`PlanSender`, in the
dispatcher) as it packs one, the worker (`PlanStore`) as it unpacks it. The sender
forgets them when its worker is replaced or a run fails, and a worker asked for a plan
it does not hold (a fresh one) raises `PlanCacheMiss`: that run fails, and the next
request carries every plan again.

The result comes back the same way, unpickled in the executor's manager thread with
the GIL held: every robot's outcome holds its waypoints, those of the robots left as
they were too (a quick run at 200 robots changes a handful). The core reads the
waypoints of changed robots (their new plans) and of the robot named first in an
unresolved conflict (traffic handling: where it meets the other), so `slim` drops the
rest.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from dispatcher.errors import DispatcherError
from dispatcher.scheduler import PlanningOutcome, PlanningRequest, RobotView
from schemas.robot import Plan

PlanKey = tuple[str, str, int]
"""(robot id, plan id, revision): one plan, for the life of a dispatcher process."""


def plan_key(plan: Plan) -> PlanKey:
    return (plan.robot_id, plan.plan_id, plan.revision)


class PlanCacheMiss(DispatcherError):
    """The worker was named a plan it does not hold (it was restarted, say)."""


@dataclass(frozen=True)
class PackedRequest:
    """A planning request without its robots' plans, and where to find each."""

    request: PlanningRequest
    """The request, every `RobotView.plan` None."""
    plans: tuple[bytes | PlanKey | None, ...]
    """Per robot of `request`: its plan in its wire JSON, the key of one the worker holds,
    or None. JSON, not the model: pydantic encodes a 1,000-waypoint plan in 0.7 ms, and
    pickle took 1.6 ms (the feeder thread holds the GIL for it), 3.1 ms to load."""


WIRE_KEPT = 8  # published payloads kept per robot (the core reads states of its last 8 plans)


class PlanSender:
    """The dispatcher's side: packs requests, remembering what the worker holds.

    The JSON of a plan is what was published for it (`published`): a full run at 200
    robots sends about every robot a new plan, and encoding them all again for the next
    request held the loop for a few hundred ms."""

    def __init__(self) -> None:
        self._held: set[PlanKey] = set()
        self._wire: dict[str, dict[PlanKey, bytes]] = {}

    def published(self, plan: Plan, payload: bytes) -> None:
        """`plan` went out as `payload`, its wire JSON: a request may carry these bytes."""
        kept = self._wire.setdefault(plan.robot_id, {})
        kept[plan_key(plan)] = payload
        while len(kept) > WIRE_KEPT:
            del kept[next(iter(kept))]

    def pack(self, request: PlanningRequest) -> PackedRequest:
        """`request` with only the plans the worker does not hold yet."""
        robots: list[RobotView] = []
        plans: list[bytes | PlanKey | None] = []
        for v in request.robots:
            if v.plan is None:
                robots.append(v)
                plans.append(None)
                continue
            key = plan_key(v.plan)
            if key in self._held:
                plans.append(key)
            else:
                wire = self._wire.get(v.robot_id, {}).get(key)
                plans.append(wire if wire is not None else v.plan.model_dump_json().encode())
            robots.append(dataclasses.replace(v, plan=None))
        self._held = {plan_key(v.plan) for v in request.robots if v.plan is not None}
        return PackedRequest(dataclasses.replace(request, robots=tuple(robots)), tuple(plans))

    def forget(self) -> None:
        """The worker may hold nothing (replaced, or a run failed): send every plan next."""
        self._held = set()


class PlanStore:
    """The worker's side: the plans of the last request, to fill in the next."""

    def __init__(self) -> None:
        self._plans: dict[PlanKey, Plan] = {}

    def unpack(self, packed: PackedRequest) -> PlanningRequest:
        """The request as the dispatcher built it; raises PlanCacheMiss for a plan not held."""
        kept: dict[PlanKey, Plan] = {}
        robots: list[RobotView] = []
        for v, sent in zip(packed.request.robots, packed.plans, strict=True):
            if sent is None:
                robots.append(v)
                continue
            if isinstance(sent, bytes):
                plan = Plan.model_validate_json(sent)
            else:
                held = self._plans.get(sent)
                if held is None:
                    raise PlanCacheMiss(f"the planning worker does not hold plan {sent[1]!r} "
                                        f"revision {sent[2]} of robot {sent[0]!r}")
                plan = held
            kept[plan_key(plan)] = plan
            robots.append(dataclasses.replace(v, plan=plan))
        self._plans = kept
        return dataclasses.replace(packed.request, robots=tuple(robots))


def slim(outcome: PlanningOutcome) -> PlanningOutcome:
    """`outcome` without the waypoints the core never reads (of robots left unchanged)."""
    read = {u.robot_id for u in outcome.unresolved}
    robots = {rid: ro if ro.changed or rid in read or not ro.waypoints
              else dataclasses.replace(ro, waypoints=())
              for rid, ro in outcome.robots.items()}
    return dataclasses.replace(outcome, robots=robots)


__all__ = ["WIRE_KEPT", "PackedRequest", "PlanCacheMiss", "PlanKey", "PlanSender", "PlanStore",
           "plan_key", "slim"]
