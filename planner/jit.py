"""The planner's compiled (numba) kernels: is the on-disk cache warm, and warm it.

numba compiles a kernel on its first call and caches the machine code beside the
source (or under `NUMBA_CACHE_DIR`). From a cold cache that takes about 90 s
on two cores, which nobody should meet in the middle of a demo or a planning
time limit: `make` warms the cache at install (`antfleet warmup`), and the
processes that plan say so in one line when they still have to compile.

numba keys a cache entry on its own source file only, so a kernel that inlines
kernels from other files (the local search inlines segments.py, state.py, ...)
would load stale code after those change. `drop_stale_kernels` guards that: it
hashes every source the kernels are compiled from (`STAMPED`) and, when the hash
differs from the one stored beside the cache, deletes those modules' cache files
so they compile afresh. `planner.seq` calls it on import, before any kernel loads.
"""

from __future__ import annotations

import hashlib
import importlib
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

# The entry points a plan calls; each pulls in the kernels it uses. When all of
# them have a valid cache entry, a plan loads code instead of compiling it.
_ENTRY_POINTS = (
    ("planner.seq.entry", "construct_colony"),
    ("planner.seq.entry", "local_search"),
    ("planner.seq.entry", "insert_unserved"),
    ("planner.seq.entry", "solution_cost"),
    ("planner.seq.entry", "route_stats"),
    ("planner.seq.entry", "repair_route"),
    ("planner.legs", "_dijkstra"),
    ("planner.legs", "_polyline_time"),
    ("planner.legs", "_leg_terms"),
    ("planner.legs", "_pose_row"),
    ("planner.smoothing", "shortcut_polyline"),
    ("planner.legs", "_curve_time"),
    ("planner.legs", "_corner_terms"),
    ("planner.blending", "blend_polyline"),
)
# Sources of the kernels, relative to the repository root: planner/seq's compile
# into one another; legs.py's kernels read planner.motion's constants and call
# planner.smoothing's and planner.blending's, which inline planner.motion's and
# planner.metrics' jitable functions (planner.jitable).
STAMPED = ("planner/seq", "planner/legs.py", "planner/motion.py", "planner/smoothing.py",
           "planner/blending.py", "planner/metrics.py", "planner/jitable.py")
_ROOT = Path(__file__).resolve().parent.parent
_STAMP_NAME = "planner-kernels.stamp"

COMPILE_ESTIMATE = "about 90 s on 2 cores"
COMPILE_NOTE = (f"compiling the planner's kernels (first run after install, "
                f"{COMPILE_ESTIMATE}; cached afterwards)")


def _sources() -> list[Path]:
    out: list[Path] = []
    for rel in STAMPED:
        p = _ROOT / rel
        out.extend(sorted(p.rglob("*.py")) if p.is_dir() else [p])
    return out


def source_stamp() -> str:
    """A hash of every kernel source (`STAMPED`), paths and contents."""
    h = hashlib.sha256()
    for p in _sources():
        h.update(p.relative_to(_ROOT).as_posix().encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()


def _probe() -> None:
    """Stands in for a kernel when asking numba where a file's cache lives."""


def _cache_dir(py_file: Path) -> Path | None:
    """Where numba caches the kernels of `py_file` (beside it or under NUMBA_CACHE_DIR)."""
    try:
        from numba.core import caching

        impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl")  # noqa: B009
        for cls in impl._locator_classes:
            loc = cls.from_function(_probe, str(py_file))
            if loc is not None:
                return Path(loc.get_cache_path())
    except Exception:  # noqa: BLE001 - a numba without these internals
        return None
    return None


def drop_stale_kernels() -> bool:
    """Delete the cached kernels of `STAMPED` when any of those sources changed since
    they were cached (or when no stamp says); True if it did. Cheap when current."""
    sources = _sources()
    home = _cache_dir(_ROOT / "planner/seq/entry.py")
    if home is None:
        return False
    stamp = source_stamp()
    stamp_file = home / _STAMP_NAME
    try:
        if stamp_file.read_text() == stamp:
            return False
    except OSError:
        pass
    for src in sources:
        where = _cache_dir(src)
        if where is None:
            continue
        for f in [*where.glob(f"{src.stem}.*.nbi"), *where.glob(f"{src.stem}.*.nbc")]:
            f.unlink(missing_ok=True)
    try:
        stamp_file.write_text(stamp)
    except OSError:
        pass
    return True


def _has_cache(module: str, name: str) -> bool:
    kernel = getattr(importlib.import_module(module), name)
    try:
        # numba's own index check: empty when missing or when the source changed since.
        return bool(kernel._cache._cache_file._load_index())
    except Exception:  # noqa: BLE001 - a numba without these internals: assume cold
        return False


def cache_is_warm() -> bool:
    """True when every planning kernel has a cache entry for its current source."""
    return all(_has_cache(m, n) for m, n in _ENTRY_POINTS)


def warm(progress: Callable[[float], None] | None = None, every_s: float = 10.0) -> float:
    """Compile (or load) every planning kernel by running tiny plans; returns seconds.

    `progress(elapsed_s)` is called every `every_s` seconds while it runs, from a
    helper thread, so a caller can show that a long compile is still moving.
    """
    import threading

    done = threading.Event()
    t0 = time.monotonic()

    def tick() -> None:
        while not done.wait(every_s):
            if progress is not None:
                progress(time.monotonic() - t0)

    ticker = threading.Thread(target=tick, name="jit-progress", daemon=True)
    ticker.start()
    try:
        _run_tiny_plans()
    finally:
        done.set()
    return time.monotonic() - t0


def _run_tiny_plans() -> None:
    """A sequencing solve and a whole `plan()` on a small map touch every kernel."""
    from planner.seq import warm_up

    warm_up()
    from planner.api import plan
    from planner.grid import OccupancyGrid
    from planner.problem import PlanningProblem, RobotStart, TaskRequest
    from planner.roadmap import build_roadmap
    from planner.seq.stop import MaxIterations
    from schemas.config import default_fleet

    cfg = default_fleet()
    robot = cfg.robots[0]

    grid = OccupancyGrid(np.zeros((40, 40), dtype=bool), resolution=0.1,
                         stations={"a": (0.5, 0.5), "b": (3.5, 3.5), "c": (0.5, 3.5)})
    start = RobotStart("warm-up", 0.5, 0.5, 0.0, 0.0, robot.kinematics, robot.footprint)
    tasks = tuple(TaskRequest(f"w{i}", "warm-up", s, 0.0, 1e6) for i, s in enumerate("bc"))
    # The shortcut's and the blend's kernels are called from Python too.
    for smoothing in ("none", "shortcut", "blend"):
        spec = cfg.roadmap.model_copy(update={"smoothing": smoothing})
        roadmap = build_roadmap(grid, robot.footprint, spec)
        plan(PlanningProblem(roadmap, (start,), tasks), MaxIterations(2), seed=0)
    # A free map blends no corner: the curve kernels Python calls, on a path with an arc.
    from planner.legs import _corner_terms, curve_time

    xy = np.array([[0.0, 0.0], [1.0, 0.0], [1.5, 0.5]])
    kappa = np.array([0.0, 0.0, 1.0])
    curve_time(xy, kappa, 0.0, robot.kinematics)
    _corner_terms(xy, kappa, 0.4, 1e-3)


__all__ = ["COMPILE_ESTIMATE", "COMPILE_NOTE", "STAMPED", "cache_is_warm", "drop_stale_kernels",
           "source_stamp", "warm"]
