"""Figures of a run (matplotlib, Agg backend: files only, no display).

- `trajectories.png`: the map with every robot's driven path, like the paper's Fig. 1.
- `gantt.png`: each robot's tasks against their time windows.
- `speed.png`: every robot's reported speed over fleet time.
"""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")  # before pyplot: never open a window, works without a display
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from fleetlog.analyze import Analysis, RunData  # noqa: E402
from fleetlog.errors import AnalysisError  # noqa: E402
from fleetlog.foxglove import occupancy_from_rle  # noqa: E402

DPI = 120


def _colors(n: int) -> list[tuple[float, float, float, float]]:
    cmap = plt.get_cmap("tab10")
    return [cmap(i % 10) for i in range(n)]


def plot_trajectories(run: RunData, ax: Axes) -> None:
    """Occupancy grid (black = occupied), stations, and each robot's path start to end."""
    m = run.map
    if m is not None:
        occ = occupancy_from_rle(m.occupancy_rle, m.width, m.height)
        extent = (m.origin_x, m.origin_x + m.width * m.resolution,
                  m.origin_y, m.origin_y + m.height * m.resolution)
        ax.imshow(occ, cmap="Greys", origin="lower", extent=extent, interpolation="nearest",
                  vmin=0, vmax=1)
        for s in m.stations:
            ax.plot(s.x, s.y, marker="s", color="tab:gray", markersize=4)
            ax.annotate(s.name, (s.x, s.y), fontsize=6, xytext=(3, 3),
                        textcoords="offset points")
    for (rid, tr), c in zip(sorted(run.trajectories.items()), _colors(len(run.trajectories)),
                            strict=True):
        ax.plot(tr.x, tr.y, color=c, linewidth=1.5, label=rid)
        if len(tr.x):
            ax.plot(tr.x[0], tr.y[0], marker="o", color=c)
            ax.plot(tr.x[-1], tr.y[-1], marker="*", color=c, markersize=10)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("Robot trajectories" + (f" on {m.name}" if m is not None else ""))
    if run.trajectories:
        ax.legend(loc="upper right", fontsize=7)


def plot_gantt(a: Analysis, ax: Axes) -> None:
    """One row per task, grouped by robot: the window as a light bar, arrival..done as a
    solid bar (green on time, red late), a cross where an unserved task's window closed."""
    rows = sorted(a.tasks, key=lambda t: (t.robot_id or "~", t.earliest, t.order_id, t.task_id))
    lanes = sorted({t.robot_id or "unassigned" for t in rows})
    colors = dict(zip(lanes, _colors(len(lanes)), strict=True))
    for y, t in enumerate(rows):
        lane = t.robot_id or "unassigned"
        ax.barh(y, t.latest - t.earliest, left=t.earliest, height=0.7, color=colors[lane],
                alpha=0.25)
        if t.arrival is not None:
            end = t.done if t.done is not None else t.arrival
            ax.barh(y, max(end - t.arrival, 0.05), left=t.arrival, height=0.35,
                    color="tab:green" if t.on_time else "tab:red")
        else:
            ax.plot(t.latest, y, marker="x", color="tab:red")
    ax.set_yticks(range(len(rows)),
                  [f"{t.robot_id or '-'}: {t.order_id}/{t.task_id}" for t in rows], fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("fleet time (s)")
    ax.set_title("Tasks against their time windows (green on time, red late, x unserved)")


def plot_speed(run: RunData, ax: Axes) -> None:
    for (rid, tr), c in zip(sorted(run.trajectories.items()), _colors(len(run.trajectories)),
                            strict=True):
        ax.plot(tr.t, tr.speed, color=c, linewidth=1.0, label=rid)
    ax.set_xlabel("fleet time (s)")
    ax.set_ylabel("speed (m/s)")
    ax.set_title("Speed over time")
    if run.trajectories:
        ax.legend(loc="upper right", fontsize=7)


def write_plots(run: RunData, a: Analysis, out_dir: str | os.PathLike[str]) -> list[str]:
    """Write the three figures as PNG into `out_dir`; returns their paths."""
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as exc:
        raise AnalysisError(f"{os.fspath(out_dir)}: cannot create plot directory: "
                            f"{exc.strerror}") from None
    jobs = [("trajectories.png", (8, 8), lambda ax: plot_trajectories(run, ax)),
            ("gantt.png", (10, min(40.0, 1.5 + 0.25 * max(1, len(a.tasks)))),
             lambda ax: plot_gantt(a, ax)),
            ("speed.png", (10, 4), lambda ax: plot_speed(run, ax))]
    paths = []
    for name, size, draw in jobs:
        fig = Figure(figsize=size)  # no pyplot state: safe to call repeatedly
        draw(fig.add_subplot())
        fig.tight_layout()
        path = os.path.join(out_dir, name)
        fig.savefig(path, dpi=DPI)
        paths.append(path)
    return paths


__all__ = ["plot_gantt", "plot_speed", "plot_trajectories", "write_plots"]
