"""Tables I-II as CSV and Markdown."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def _pm(row: dict[str, Any], key: str, digits: int) -> str:
    return f"{row[key]:.{digits}f} ± {row[key + '_std']:.{digits}f}"


def _p(row: dict[str, Any], key: str) -> str:
    v = row.get(key)
    return "—" if v is None else (f"{v:.2g}" if v >= 1e-4 else "<1e-4")


def table1_md(rows: list[dict[str, Any]]) -> str:
    out = [
        "| Method | runs | Length (m) | Time (s) | Turning (rad) | Total turn (rad) | "
        "Smoothness (rad) | p length | p turning | p smooth | p time |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        out.append(
            f"| {r['method']} | {r['runs']} | {_pm(r, 'length_m', 2)} | "
            f"{_pm(r, 'time_s', 3)} | {_pm(r, 'turning_rad', 4)} | "
            f"{_pm(r, 'total_turn_rad', 2)} | {_pm(r, 'smoothness', 4)} | "
            f"{_p(r, 'p_length')} | {_p(r, 'p_mean_turn')} | {_p(r, 'p_smoothness')} | "
            f"{_p(r, 'p_seconds')} |"
        )
    return "\n".join(out) + "\n"


def table2_md(rows: list[dict[str, Any]]) -> str:
    out = [
        "| Method | runs | Task completion (%) | Makespan (s) | Time (s) | F (eq. 8) | "
        "p completion | p F |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        out.append(
            f"| {r['method']} | {r['runs']} | {_pm(r, 'completion_pct', 1)} | "
            f"{_pm(r, 'makespan_s', 2)} | {_pm(r, 'time_s', 3)} | {_pm(r, 'F', 3)} | "
            f"{_p(r, 'p_completion')} | {_p(r, 'p_objective')} |"
        )
    return "\n".join(out) + "\n"
