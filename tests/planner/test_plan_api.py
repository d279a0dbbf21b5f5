"""planner.api.plan on the paper map: on-time routes, roadmap waypoints, exact times."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.api import (
    REASON_CONFLICT,
    REASON_UNREACHABLE,
    PlanResult,
    earliest_arrival,
    plan,
    prepare,
)
from planner.errors import ProblemError
from planner.motion import rotation_time, run_time, wrap_angle
from planner.objective import evaluate_F
from planner.paths import RobotRoute
from planner.problem import PlanningProblem, RobotStart, TaskRequest
from planner.roadmap import Roadmap
from planner.seq import MaxIterations, evaluate
from schemas.config import Kinematics, ObjectiveWeights
from tests.planner.test_legs import GridRoadmap

# Iteration-bounded, never clock-bounded: the same seed must give the same answer even
# when the first call pays for compiling the solver's kernels.
STOP = MaxIterations(60)


def _at_dock(rm: Roadmap, robot_id: str, dock: str, ready_at: float = 0.0) -> RobotStart:
    x, y = rm.positions[rm.stations[dock]]
    return RobotStart(robot_id, float(x), float(y), math.pi / 2, ready_at)


@pytest.fixture(scope="module")
def paper_problem(paper_roadmap: Roadmap) -> PlanningProblem:
    """3 robots at the docks (one slightly off its node), 8 tasks with 5-45 s windows."""
    rm = paper_roadmap
    robots = (
        _at_dock(rm, "r1", "dock1"),
        _at_dock(rm, "r2", "dock2", ready_at=1.0),
        RobotStart("r3", 12.3, 0.9, math.pi / 2,
                   kinematics=Kinematics(max_speed=1.2, rotation_rate=2.0)),
    )
    spec = [("s01", 0, 15), ("s05", 5, 30), ("s09", 10, 40), ("s02", 0, 20), ("s06", 5, 35),
            ("s03", 0, 15), ("s07", 5, 30), ("s12", 10, 45)]
    tasks = tuple(TaskRequest(f"t{i + 1}", f"o{i // 3}", st, lo, hi, 1.0)
                  for i, (st, lo, hi) in enumerate(spec))
    return PlanningProblem(rm, robots, tasks, ObjectiveWeights(), math.pi / 8)


@pytest.fixture(scope="module")
def paper_result(paper_problem: PlanningProblem) -> PlanResult:
    return plan(paper_problem, STOP, seed=3)


def _replay(route: RobotRoute, robot: RobotStart, tasks: dict[str, TaskRequest]) -> list[float]:
    """Arrival times recomputed from the waypoint geometry alone (not from their `t`):
    turn in place, then drive each straight run rest to rest; hold at tasks."""
    kin = robot.kinematics
    wps = route.waypoints
    at_task = {rt.waypoint_index: tasks[rt.task_id] for rt in route.tasks}
    t, theta = robot.ready_at, robot.theta
    arrivals = []
    i = 0
    while i < len(wps) - 1:
        a, b = wps[i], wps[i + 1]
        if math.hypot(b.x - a.x, b.y - a.y) < 1e-9:
            if i in at_task:  # the hold after a task arrival
                arrivals.append(t)
                task = at_task[i]
                t = max(t, task.earliest) + task.service_time
            i += 1
            continue
        h = math.atan2(b.y - a.y, b.x - a.x)
        j, length = i + 1, math.hypot(b.x - a.x, b.y - a.y)
        while j < len(wps) - 1 and j not in at_task:
            c, d = wps[j], wps[j + 1]
            step = math.hypot(d.x - c.x, d.y - c.y)
            if step < 1e-9 or abs(wrap_angle(math.atan2(d.y - c.y, d.x - c.x) - h)) > 1e-3:
                break
            length += step
            j += 1
        t += rotation_time(h - theta, kin) + run_time(length, kin)
        theta = h
        i = j
    if i in at_task:
        arrivals.append(t)
    return arrivals


def test_paper_map_routes_are_on_time(paper_problem: PlanningProblem,
                                      paper_result: PlanResult) -> None:
    """All 8 tasks are served inside their windows, each exactly once."""
    res = paper_result
    assert res.unserved == {}
    assert res.served == res.on_time == 8
    served = [t for r in res.routes.values() for t in r.task_ids]
    assert sorted(served) == sorted(t.task_id for t in paper_problem.tasks)
    by_id = {t.task_id: t for t in paper_problem.tasks}
    for route in res.routes.values():
        for rt in route.tasks:
            task = by_id[rt.task_id]
            assert rt.on_time and rt.arrival <= task.latest
            assert rt.start == pytest.approx(max(rt.arrival, task.earliest))
            assert rt.end == pytest.approx(rt.start + task.service_time)
    assert res.metrics.completion_pct == 100.0


def test_waypoints_are_roadmap_points_with_monotone_times(
        paper_problem: PlanningProblem, paper_result: PlanResult) -> None:
    """Every waypoint after the start pose is a roadmap node, consecutive nodes are edges,
    and planned times never decrease."""
    rm = paper_problem.roadmap
    for rid, route in paper_result.routes.items():
        robot = paper_problem.robot(rid)
        first = route.waypoints[0]
        assert (first.x, first.y, first.t) == pytest.approx((robot.x, robot.y, robot.ready_at))
        nodes = []
        for wp in route.waypoints[1:]:
            d = np.hypot(rm.positions[:, 0] - wp.x, rm.positions[:, 1] - wp.y)
            assert d.min() < 1e-9, f"{rid}: waypoint ({wp.x}, {wp.y}) is not a roadmap node"
            nodes.append(int(np.argmin(d)))
        for a, b in zip(nodes[:-1], nodes[1:], strict=True):
            assert a == b or rm.graph.has_edge(a, b)
        ts = [wp.t for wp in route.waypoints]
        assert all(t1 >= t0 - 1e-9 for t0, t1 in zip(ts[:-1], ts[1:], strict=True))
        for rt in route.tasks:
            assert route.waypoints[rt.waypoint_index].t == pytest.approx(rt.arrival)
            hold = route.waypoints[rt.waypoint_index + 1]
            arrive = route.waypoints[rt.waypoint_index]
            assert (hold.x, hold.y) == (arrive.x, arrive.y) and hold.t == pytest.approx(rt.end)


def test_arrivals_agree_with_independent_replay(paper_problem: PlanningProblem,
                                                paper_result: PlanResult) -> None:
    """Arrival times equal a replay of the waypoint geometry with the motion primitives."""
    tasks = {t.task_id: t for t in paper_problem.tasks}
    for rid, route in paper_result.routes.items():
        replay = _replay(route, paper_problem.robot(rid), tasks)
        assert replay == pytest.approx([rt.arrival for rt in route.tasks], abs=1e-6)


def test_driven_times_never_exceed_the_sequencing_schedule(
        paper_problem: PlanningProblem, paper_result: PlanResult) -> None:
    """The instance's travel times bound the expanded arrivals (departure turns included),
    so a sequence feasible for the ACO stays on time when driven."""
    prep = prepare(paper_problem)
    assert prep.instance is not None
    node_of = {paper_problem.tasks[k].task_id: len(paper_problem.robots) + pos
               for pos, k in enumerate(prep.task_index)}
    routes = [[node_of[t] for t in paper_result.routes[r.robot_id].task_ids]
              for r in paper_problem.robots]
    ev = evaluate(prep.instance, routes)
    assert ev.feasible
    for route in paper_result.routes.values():
        for rt in route.tasks:
            assert rt.arrival <= ev.arrival[node_of[rt.task_id]] + 1e-9


def test_robot_far_from_roadmap_is_named(paper_problem: PlanningProblem) -> None:
    """A start pose nowhere near the roadmap is a ProblemError naming the robot."""
    far = RobotStart("lost", -50.0, -50.0, 0.0)
    bad = PlanningProblem(paper_problem.roadmap, (far,), paper_problem.tasks)
    with pytest.raises(ProblemError, match=r"robots\[0\] 'lost' start"):
        plan(bad, STOP)


def test_objective_is_eq8_on_final_paths(paper_result: PlanResult) -> None:
    """F is recomputed from the final paths' metrics with the problem's fixed normalisers."""
    res = paper_result
    m, w, n = res.metrics, res.weights, res.normalisers
    expected = (w.w1 * m.length / n.length + w.w2 * m.makespan / n.makespan
                + w.w3 * m.turns / n.turns + w.w4 * m.f4 / n.smoothness)
    assert evaluate_F(res) == pytest.approx(expected)
    assert res.objective == pytest.approx(expected)
    assert m.length == pytest.approx(sum(r.metrics.length for r in res.routes.values()))


def test_same_seed_same_answer(paper_problem: PlanningProblem, paper_result: PlanResult) -> None:
    """An iteration-bounded plan is a function of its seed."""
    again = plan(paper_problem, STOP, seed=3)
    assert again.assignment() == paper_result.assignment()
    assert again.objective == paper_result.objective


def test_warm_start_keeps_the_previous_plan(paper_problem: PlanningProblem,
                                            paper_result: PlanResult) -> None:
    """With no iterations a warm start from a previous result is kept (or improved)."""
    warm = plan(paper_problem, MaxIterations(0), seed=9, warm_start=paper_result)
    assert warm.served >= paper_result.served
    assert warm.history[-1][3] <= paper_result.history[-1][3] + 1e-9
    # A mapping warm start may name tasks and robots that are gone.
    seqs = paper_result.assignment()
    seqs["r1"] = seqs["r1"] + ["gone-task"]
    seqs["ghost"] = ["t1"]
    again = plan(paper_problem, MaxIterations(0), seed=9, warm_start=seqs)
    assert again.served == warm.served


def test_insertion_only_keeps_every_sequence_and_places_the_rest(
        paper_problem: PlanningProblem, paper_result: PlanResult) -> None:
    """A quick run's planner: the warm start's sequences stay in their order, and each
    task left out of it is inserted somewhere (the paper problem has room for all)."""
    seqs = paper_result.assignment()
    rid = max(seqs, key=lambda r: len(seqs[r]))
    left_out = seqs[rid].pop(len(seqs[rid]) // 2)
    quick = plan(paper_problem, MaxIterations(0), seed=9, warm_start=seqs, insert_only=True)
    assert quick.iterations == 0 and quick.served == paper_result.served
    got = quick.assignment()
    for r, seq in seqs.items():
        assert [t for t in got[r] if t != left_out] == seq
    assert sum(t == left_out for g in got.values() for t in g) == 1


def test_earliest_arrival_is_the_direct_leg(paper_problem: PlanningProblem,
                                            paper_result: PlanResult) -> None:
    """earliest_arrival is a lower bound of every planned arrival and is attained directly."""
    for route in paper_result.routes.values():
        for rt in route.tasks:
            assert earliest_arrival(paper_problem, rt.task_id) <= rt.arrival + 1e-9
        if route.tasks:  # the first task of a robot is reached by its direct leg
            robot = paper_problem.robot(route.robot_id)
            single = PlanningProblem(paper_problem.roadmap, (robot,),
                                     (paper_problem.task(route.tasks[0].task_id),))
            assert earliest_arrival(single, route.tasks[0].task_id) == pytest.approx(
                route.tasks[0].arrival)
    with pytest.raises(ProblemError, match="'nope'"):
        earliest_arrival(paper_problem, "nope")


def test_unserved_tasks_have_reasons() -> None:
    """Unreachable, too-late and conflicting tasks are reported with their reason."""
    # Column x=3 is a wall: c4_* and beyond cannot be reached from the robot at c0_0.
    rm = GridRoadmap(7, 3, blocked=frozenset({(3, 0), (3, 1), (3, 2)}))
    robot = RobotStart("r1", 0.0, 0.0, 0.0)
    tasks = (
        TaskRequest("far", "o", "c5_1", 0.0, 100.0),
        TaskRequest("late", "o", "c2_2", 0.0, 1.0),
        TaskRequest("a", "o", "c0_2", 0.0, 5.0),
        TaskRequest("b", "o", "c2_0", 0.0, 5.0),
    )
    res = plan(PlanningProblem(rm, (robot,), tasks), STOP, seed=0)
    assert res.unserved["far"] == REASON_UNREACHABLE
    direct = earliest_arrival(PlanningProblem(rm, (robot,), tasks), "late")
    assert res.unserved["late"] == (
        f"infeasible window: earliest possible arrival {direct:.1f} s > latest 1.0 s")
    # a and b are each reachable in time alone, but not both by one robot.
    assert res.served == 1
    left = {"a", "b"} - set(res.routes["r1"].task_ids)
    assert len(left) == 1 and res.unserved[left.pop()] == REASON_CONFLICT
    assert res.metrics.tasks == 4 and res.metrics.on_time == 1


def test_no_tasks_gives_idle_routes() -> None:
    """A problem without tasks plans idle robots standing at their start."""
    rm = GridRoadmap(3, 3)
    res = plan(PlanningProblem(rm, (RobotStart("r1", 1.0, 1.0, 0.0),), ()), STOP)
    route = res.routes["r1"]
    assert route.task_ids == () and len(route.waypoints) == 1
    assert res.unserved == {} and res.served == 0


def test_shared_station_tasks_get_their_own_waypoints() -> None:
    """Two tasks at one station: a zero-length leg still yields arrival + hold waypoints."""
    rm = GridRoadmap(4, 1)
    tasks = (TaskRequest("x", "o", "c3_0", 0.0, 50.0, 2.0),
             TaskRequest("y", "o", "c3_0", 0.0, 50.0, 3.0))
    res = plan(PlanningProblem(rm, (RobotStart("r1", 0.0, 0.0, 0.0),), tasks), STOP)
    route = res.routes["r1"]
    assert len(route.tasks) == 2
    first, second = route.tasks
    assert second.arrival == pytest.approx(first.end)
    assert second.end == pytest.approx(first.end + tasks[[t.task_id for t in tasks].index(
        second.task_id)].service_time)
    assert route.waypoints[second.waypoint_index].t == pytest.approx(second.arrival)


def test_progress_callback_and_fixed_normalisers(paper_problem: PlanningProblem,
                                                 paper_result: PlanResult) -> None:
    """on_iteration sees every iteration; the normalisers depend on the problem only."""
    seen: list[int] = []
    other = plan(paper_problem, MaxIterations(5), seed=11,
                 on_iteration=lambda info: seen.append(info.iteration))
    assert seen == [1, 2, 3, 4, 5] and other.iterations == 5
    assert other.normalisers == paper_result.normalisers
