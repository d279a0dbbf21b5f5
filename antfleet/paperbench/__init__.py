"""The paper's experiment (sec. III, Tables I-II, Figs. 1-2), reproduced with our planners.

Setup (paper sec. III, with what the paper leaves open fixed here and stated):
- map: `generate_warehouse(WarehouseMapSpec())`, 20 m x 20 m at 0.1 m, static shelves;
  the lattice roadmap of planner.roadmap (0.5 m) for ACO/GA/PSO.
- one robot (the paper's Fig. 1 shows one vehicle) at dock1, heading +y, with the
  default kinematics: 1.0 m/s, 1.0 m/s^2 acceleration and deceleration, rotation in
  place at pi/2 rad/s; footprint 0.6 m x 0.4 m (bounding radius 0.36 m).
  `--robots N` puts N robots at dock1..dockN (the paper does not say how many).
- per run, n tasks with n uniform in --tasks (5-20), at distinct shelf stations
  (16 on this map; beyond 16 stations repeat), service time 0 s. Each window is
  [min(a, b), max(a, b)] of two independent uniform draws a, b in [5 s, 30 s],
  redrawn while narrower than 1 s. Times are from the plan start (t = 0).
- every method gets the same seeded scenarios; run i uses seed (S, i).

Methods: ACO (planner.plan), GA and PSO (planner.baselines) on the same SeqInstance
(same F, same count of evaluated solutions: 1 + ants x iterations), A*, Hybrid A*,
RRT* and RRT* with shortcut smoothing on the occupancy grid visiting tasks in
earliest-deadline-first order (a task is skipped when the planned path reaches it
after its window closes), EDF on the roadmap (the ACO's paths with the EDF order,
separating the effect of the order from that of the graph), and the exact optimum
of the sequencing instance where it has at most EXACT_MAX tasks (the tasks that
can be reached inside their windows at all).

All metrics come from planner.metrics on the final paths. Planning time is wall
time on a shared machine (noisy): for the roadmap methods it includes building the
turn-aware leg tables (paid once per scenario and charged to each of them).
"""
