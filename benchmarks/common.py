"""Helpers shared by benchmark scripts: where the data is, timing, a table, a JSON file."""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parent.parent
OUT_DIR = REPO_ROOT / "bench-out"


def shared_benchmarks(*parts: str) -> Path | None:
    """`../shared/benchmarks/<parts>` relative to the repo root, or None when it is absent."""
    p = REPO_ROOT.parent / "shared" / "benchmarks"
    p = p.joinpath(*parts)
    return p if p.exists() else None


def median_seconds(fn: Callable[[], object], repeat: int = 5) -> tuple[float, list[float]]:
    """Median wall-clock seconds of `repeat` calls of fn, and all the samples."""
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples), samples


def print_table(rows: Sequence[dict[str, Any]], columns: Sequence[str]) -> None:
    """Print rows as an aligned plain-text table (floats with 4 significant digits)."""

    def fmt(v: Any) -> str:
        return f"{v:.4g}" if isinstance(v, float) else str(v)

    cells = [[fmt(r.get(c, "")) for c in columns] for r in rows]
    widths = [max([len(c)] + [len(row[i]) for row in cells]) for i, c in enumerate(columns)]
    print("  ".join(c.ljust(w) for c, w in zip(columns, widths, strict=True)))
    print("  ".join("-" * w for w in widths))
    for row in cells:
        print("  ".join(v.ljust(w) for v, w in zip(row, widths, strict=True)))


def peer_summary(rows: Sequence[dict[str, Any]], peer: str) -> dict[str, Any]:
    """`peer`'s gaps over `rows` (each holding `rows[i][peer]` with gap, feasible,
    seconds) as summary fields `<peer>_mean_gap` etc.; the feasible-only gaps beside,
    since a run that leaves jobs out has a shorter, not a better, tour."""
    runs = [r[peer] for r in rows]
    gaps = [x["gap"] for x in runs]
    ok = [x["gap"] for x in runs if x["feasible"]]
    return {
        f"{peer}_mean_gap": statistics.mean(gaps),
        f"{peer}_median_gap": statistics.median(gaps),
        f"{peer}_max_gap": max(gaps),
        f"{peer}_feasible": sum(bool(x["feasible"]) for x in runs),
        f"{peer}_feasible_mean_gap": statistics.mean(ok) if ok else None,
        f"{peer}_feasible_max_gap": max(ok) if ok else None,
        f"{peer}_mean_seconds": statistics.mean(x["seconds"] for x in runs),
        f"{peer}_max_seconds": max(x["seconds"] for x in runs),
    }


def write_json(name: str | Path, data: Any) -> Path:
    """Write `data` to bench-out/<name>.json, or to `name` itself when it is a Path
    (parent directories created); returns the path."""
    path = name if isinstance(name, Path) else OUT_DIR / f"{name}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2) + "\n")
    return path


__all__ = ["OUT_DIR", "REPO_ROOT", "median_seconds", "print_table", "shared_benchmarks",
           "write_json"]
