"""Each robot's driven path so far, bounded, for the dashboard's live f1, f3 and f4.

The run analysis (`antfleet analyze`) simplifies each robot's whole recorded path to
its turning points (`fleetlog.analyze.simplify`) and applies `planner.metrics` to
them. A live view cannot keep every state, so a robot keeps the turning points of
what is settled plus the raw tail since: once the tail holds FOLD_POINTS points it is
simplified, and all up to its last interior turning point becomes settled. The tail
then starts on a turning point, as a stretch of the whole-run simplification would,
so the seam adds no false vertex. Past MAX_VERTICES settled points the older half is
folded into running sums; at that seam one f4 term (a pair of consecutive turning
angles) is lost, once per fold: every 2,000 turns or so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fleetlog.analyze import simplify
from planner.metrics import MIN_STEP, path_metrics

FOLD_POINTS = 500  # raw points in a tail before it is simplified (50 s at 10 Hz)
MAX_VERTICES = 4_000  # settled turning points kept (~0.3 MB a robot) before the older half folds


@dataclass
class PathSums:
    """f1, f3, the total turned angle and f4 of a path (or of several added up)."""

    length: float = 0.0
    turns: int = 0
    turning_rad: float = 0.0
    f4: float = 0.0

    def __add__(self, other: PathSums) -> PathSums:
        return PathSums(self.length + other.length, self.turns + other.turns,
                        self.turning_rad + other.turning_rad, self.f4 + other.f4)


def _sums(xy: np.ndarray, threshold: float) -> PathSums:
    if len(xy) < 2:
        return PathSums()
    m = path_metrics(xy, threshold)
    return PathSums(m.length, m.turns, m.turning_rad, m.f4)


@dataclass
class DrivenPath:
    """One robot's path: settled turning points, the raw tail after them, folded sums.
    `threshold`: the turn threshold f3 counts over (the fleet's planner config)."""

    threshold: float
    settled: list[tuple[float, float]] = field(default_factory=list)
    tail: list[tuple[float, float]] = field(default_factory=list)  # tail[0]: the anchor
    folded: PathSums = field(default_factory=PathSums)
    last: tuple[float, float] | None = None  # the previous point added, kept or not

    def add(self, x: float, y: float) -> None:
        # A step as short as this is dropped by the analysis too (planner.metrics.dedupe
        # compares consecutive points): a robot standing still costs nothing.
        last, self.last = self.last, (x, y)
        if last is not None and math.hypot(x - last[0], y - last[1]) <= MIN_STEP:
            return
        self.tail.append((x, y))
        if len(self.tail) >= FOLD_POINTS:
            self._settle()
        if len(self.settled) > MAX_VERTICES:
            self._fold()

    def _settle(self) -> None:
        raw = np.asarray(self.tail, dtype=float)
        s = simplify(raw)
        if len(s) < 3:  # one straight run so far: its ends say all of it
            self.tail = [self.tail[0], self.tail[-1]]
            return
        self.settled += [(float(x), float(y)) for x, y in s[:-2]]
        at = int(np.flatnonzero((raw == s[-2]).all(axis=1))[-1])
        self.tail = self.tail[at:]

    def _fold(self) -> None:
        """The older half's sums into `folded`. Its last segment stays too (the turn at
        its end needs it), so that segment's length is taken off the folded sum."""
        k = len(self.settled) // 2
        older = np.asarray(self.settled[:k + 1], dtype=float)
        part = _sums(older, self.threshold)
        part.length -= float(np.hypot(*(older[-1] - older[-2])))
        self.folded = self.folded + part
        self.settled = self.settled[k - 1:]

    def sums(self) -> PathSums:
        """This robot's f1, f3, total turning and f4 so far."""
        tail = simplify(np.asarray(self.tail, dtype=float)) if self.tail else np.zeros((0, 2))
        pts = np.concatenate([np.asarray(self.settled, dtype=float).reshape(-1, 2), tail])
        return self.folded + _sums(pts, self.threshold)


__all__ = ["DrivenPath", "FOLD_POINTS", "MAX_VERTICES", "PathSums"]
