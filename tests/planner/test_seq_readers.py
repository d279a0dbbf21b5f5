"""TSPTW (López-Ibáñez format) and Solomon VRPTW readers and their solve_* entry points."""

from __future__ import annotations

from pathlib import Path

import pytest

from planner.errors import ProblemError
from planner.solomon import read_solomon, solve_solomon_file
from planner.tsptw import read_tsptw, solve_tsptw_file, tour_cost
from schemas.config import AcoConfig

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "benchmarks"
FAST = AcoConfig(max_iterations=30)

TINY_TSPTW = """4
0 3 4 5
3 0 2 6
4 2 0 3
5 6 3 0
0 100
0 4
0 100
10 20
# a comment line
"""


def test_tsptw_tiny_file(tmp_path: Path) -> None:
    """A synthetic file: rows read as a number stream, windows respected, tour from 0."""
    f = tmp_path / "tiny.txt"
    f.write_text(TINY_TSPTW.replace("0 3 4 5\n", "0 3\n4 5\n"))  # a wrapped row
    inst = read_tsptw(f)
    assert inst.n == 4 and inst.dist[0, 3] == 5 and inst.latest[1] == 4
    out = solve_tsptw_file(f, seed=0, time_limit=5.0, params=FAST)
    assert set(out) == {"cost", "tour", "feasible", "seconds"}
    assert out["tour"] == [0, 1, 2, 3] and out["feasible"]
    assert out["cost"] == tour_cost(inst, out["tour"])[0] == 3 + 2 + 3 + 5


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", "empty"),
        ("3\n0 1 2\n1 0 x\n", r":3: not a number"),
        ("3\n0 1 2\n1 0 1\n2 1 0\n0 10\n0 10\n", "ends early in the time windows"),
        ("3\n0 1 2\n1 0 1\n", "ends early in the matrix"),
        ("3\n0 1 2\n1 0 1\n2 1 0\n0 10\n5 1\n0 10\n", r":6: node 1 window"),
        ("1.5\n", "node count"),
        ("2\n0 1\n1 0\n0 9\n0 9\n7\n", r":6: unexpected extra"),
    ],
)
def test_tsptw_bad_files(tmp_path: Path, text: str, match: str) -> None:
    """Malformed TSPTW files raise ProblemError naming the line."""
    f = tmp_path / "bad.txt"
    f.write_text(text)
    with pytest.raises(ProblemError, match=match):
        read_tsptw(f)
    with pytest.raises(ProblemError, match="cannot read"):
        read_tsptw(tmp_path / "missing.txt")


def test_tsptw_dumas_instance() -> None:
    """Dumas n20w20.001 from ../shared: the proven optimum 378, feasible."""
    f = SHARED / "tsptw" / "instances" / "Dumas" / "n20w20.001.txt"
    if not f.exists():
        pytest.skip(f"{f} not present")
    out = solve_tsptw_file(f, seed=1, time_limit=10.0, params=FAST)
    assert out["feasible"] and out["cost"] == 378
    assert tour_cost(read_tsptw(f), out["tour"]) == (378, True)


TINY_SOLOMON = """TINY

VEHICLE
NUMBER     CAPACITY
  3         10

CUSTOMER
CUST NO.  XCOORD.   YCOORD.    DEMAND   READY TIME  DUE DATE   SERVICE   TIME

    0      0          0          0          0       1000          0
    1      3          4          6          0        100         10
    2      6          8          6          0        100         10
    3      0          1          2          0        100          1
"""


def test_solomon_tiny_file(tmp_path: Path) -> None:
    """Capacity splits the customers; distances truncated to one decimal; routes use file ids."""
    f = tmp_path / "tiny.txt"
    f.write_text(TINY_SOLOMON)
    inst = read_solomon(f)
    assert inst.vehicles == 3 and inst.capacity == 10 and inst.n == 4
    out = solve_solomon_file(f, time_limit=5.0, seed=0, params=FAST)
    assert set(out) == {"vehicles", "distance", "routes", "feasible", "seconds"}
    assert out["feasible"] and out["vehicles"] == 2
    assert sorted(c for r in out["routes"] for c in r) == [1, 2, 3]
    assert read_solomon(f, customers=2).n == 3


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda s: s.replace("VEHICLE", "VEHICLES"), "VEHICLE or CUSTOMER"),
        (lambda s: s.replace("  3         10", "  0         10"), "NUMBER"),
        (
            lambda s: s.replace("0        100         10\n    2", "0        100\n    2"),
            r":11: expected 7",
        ),
        (
            lambda s: s.replace(
                "6          0        100         10\n    2",
                "6        200        100         10\n    2",
            ),
            r":11: READY TIME",
        ),
    ],
)
def test_solomon_bad_files(tmp_path: Path, edit, match: str) -> None:  # type: ignore[no-untyped-def]
    """Malformed Solomon files raise ProblemError naming the line or field."""
    f = tmp_path / "bad.txt"
    f.write_text(edit(TINY_SOLOMON))
    with pytest.raises(ProblemError, match=match):
        read_solomon(f)


def test_solomon_c101_25() -> None:
    """C101 with 25 customers from ../shared: feasible, near the best known 191.3."""
    f = SHARED / "vrptw" / "solomon" / "C101.txt"
    if not f.exists():
        pytest.skip(f"{f} not present")
    out = solve_solomon_file(f, customers=25, time_limit=10.0, seed=0, params=FAST)
    assert out["feasible"]
    assert out["distance"] <= 191.3 * 1.01
    with pytest.raises(ProblemError, match="customers"):
        read_solomon(f, customers=101)
