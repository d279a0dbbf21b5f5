"""Tables I-II's statistics: mean and deviation per method, paired Wilcoxon p-values."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from antfleet.paperbench.scenarios import METHODS, MethodRun

# ---------------------------------------------------------------- statistics


def wilcoxon_signed_rank(x: Sequence[float], y: Sequence[float]) -> float:
    """Two-sided p-value of the paired Wilcoxon signed-rank test (Wilcoxon 1945).

    Zero differences are dropped; ties get average ranks. Exact (the permutation
    distribution of the rank sum, ties included) for up to 60 non-zero pairs, a
    normal approximation with tie and continuity correction beyond.
    """
    d = np.asarray(x, dtype=float) - np.asarray(y, dtype=float)
    d = d[np.abs(d) > 1e-12 * max(1.0, float(np.abs(d).max(initial=0.0)))]
    n = len(d)
    if n == 0:
        return 1.0
    a = np.abs(d)
    order = np.argsort(a, kind="stable")
    ranks = np.empty(n)
    i = 0
    sa = a[order]
    while i < n:
        j = i
        while j + 1 < n and math.isclose(sa[j + 1], sa[i], rel_tol=1e-9, abs_tol=1e-12):
            j += 1
        ranks[order[i : j + 1]] = (i + j) / 2.0 + 1.0
        i = j + 1
    w_plus = float(ranks[d > 0].sum())
    if n <= 60:
        r2 = np.rint(2 * ranks).astype(np.int64)  # average ranks are multiples of 1/2
        total = int(r2.sum())
        dist = np.zeros(total + 1)
        dist[0] = 1.0
        for r in r2:
            dist[r:] = dist[r:] + dist[: total + 1 - r].copy()
        dist /= dist.sum()
        w2 = int(round(2 * w_plus))
        lo = float(dist[: w2 + 1].sum())
        hi = float(dist[w2:].sum())
        return min(1.0, 2.0 * min(lo, hi))
    mean = n * (n + 1) / 4.0
    _, counts = np.unique(ranks, return_counts=True)
    var = n * (n + 1) * (2 * n + 1) / 24.0 - float((counts**3 - counts).sum()) / 48.0
    z = (abs(w_plus - mean) - 0.5) / math.sqrt(var)
    return min(1.0, math.erfc(z / math.sqrt(2.0)))


def _ms(v: Sequence[float]) -> tuple[float, float]:
    a = np.asarray(v, dtype=float)
    return (float(a.mean()), float(a.std())) if len(a) else (math.nan, math.nan)


def summarise(runs: list[MethodRun]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Rows of Tables I and II (mean, std per method; p-values vs ACO on paired runs)."""
    by: dict[str, dict[int, MethodRun]] = {}
    for r in runs:
        by.setdefault(r.method, {})[r.scenario] = r
    aco = by.get("ACO", {})
    t1, t2 = [], []
    for m in METHODS:
        rs = list(by.get(m, {}).values())
        if not rs:
            continue
        base = {"method": m, "runs": len(rs)}
        row1 = dict(base)
        for name, attr in (
            ("length_m", "length"),
            ("time_s", "seconds"),
            ("turning_rad", "mean_turn"),
            ("total_turn_rad", "total_turn"),
            ("smoothness", "smoothness"),
        ):
            row1[name], row1[name + "_std"] = _ms([getattr(r, attr) for r in rs])
        row2 = dict(base)
        for name, attr in (
            ("completion_pct", "completion"),
            ("makespan_s", "makespan"),
            ("time_s", "seconds"),
            ("F", "objective"),
        ):
            row2[name], row2[name + "_std"] = _ms([getattr(r, attr) for r in rs])
        row2["failures"] = sum(1 for r in rs if r.failure)
        if m != "ACO" and aco:
            common = sorted(set(aco) & set(by[m]))
            for row, attrs in (
                (row1, ("length", "mean_turn", "smoothness", "seconds")),
                (row2, ("completion", "objective")),
            ):
                for attr in attrs:
                    row[f"p_{attr}"] = wilcoxon_signed_rank(
                        [getattr(aco[s], attr) for s in common],
                        [getattr(by[m][s], attr) for s in common],
                    )
        t1.append(row1)
        t2.append(row2)
    return t1, t2
