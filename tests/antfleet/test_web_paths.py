"""The dashboard's live f1-f4: each robot's bounded driven path against the run analysis."""

from __future__ import annotations

import math

import numpy as np
import pytest

from antfleet.web import paths
from antfleet.web.paths import DrivenPath
from fleetlog.analyze import simplify
from planner.metrics import path_metrics

THRESHOLD = 0.3


def lattice_walk(legs: int, seed: int = 0, step: float = 0.1) -> list[tuple[float, float]]:
    """Straight runs at 45-degree multiples sampled every `step`, as states come in."""
    rng = np.random.default_rng(seed)
    x = y = h = 0.0
    pts = [(x, y)]
    for _ in range(legs):
        h += float(rng.choice([-math.pi / 2, -math.pi / 4, 0.0, math.pi / 4, math.pi / 2]))
        for _ in range(int(rng.uniform(1.0, 6.0) / step)):
            x, y = x + step * math.cos(h), y + step * math.sin(h)
            pts.append((x, y))
    return pts


def test_live_sums_equal_the_analysis_of_the_whole_path() -> None:
    """While nothing is folded, f1, f3, turning and f4 are the whole-run analysis' own
    (simplify, then planner.metrics), although the tail was settled many times."""
    pts = lattice_walk(300)
    path = DrivenPath(THRESHOLD)
    for p in pts:
        path.add(*p)
    ref = path_metrics(simplify(np.asarray(pts)), THRESHOLD)
    got = path.sums()
    assert len(pts) > 20 * paths.FOLD_POINTS and len(path.tail) < paths.FOLD_POINTS
    assert got.length == pytest.approx(ref.length, rel=1e-9)
    assert got.turns == ref.turns and got.f4 == pytest.approx(ref.f4, rel=1e-9)
    assert got.turning_rad == pytest.approx(ref.turning_rad, rel=1e-9)


def test_memory_is_bounded_and_folding_keeps_f1_and_f3(monkeypatch: pytest.MonkeyPatch) -> None:
    """Past MAX_VERTICES the older half folds into sums: the points kept stay bounded, f1 and
    f3 stay exact, and f4 loses one term per fold at most."""
    monkeypatch.setattr(paths, "FOLD_POINTS", 100)
    monkeypatch.setattr(paths, "MAX_VERTICES", 40)
    pts = lattice_walk(300, seed=1)
    path = DrivenPath(THRESHOLD)
    for p in pts:
        path.add(*p)
        assert len(path.settled) <= 41 and len(path.tail) <= 100
    ref = path_metrics(simplify(np.asarray(pts)), THRESHOLD)
    got = path.sums()
    assert got.length == pytest.approx(ref.length, rel=1e-9)
    assert got.turns == ref.turns
    assert 0.8 * ref.f4 <= got.f4 <= ref.f4 + 1e-9


def test_a_robot_standing_still_adds_nothing() -> None:
    path = DrivenPath(THRESHOLD)
    for _ in range(3 * paths.FOLD_POINTS):
        path.add(1.0, 2.0)
    got = path.sums()
    assert (got.length, got.turns, got.f4) == (0.0, 0, 0.0) and path.tail == [(1.0, 2.0)]
