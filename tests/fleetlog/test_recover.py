"""Files cut like a SIGKILL leaves them: readable up to the cut, recoverable whole."""

from __future__ import annotations

from pathlib import Path

import pytest

from antfleet.cli import main
from fleetlog.reader import RunReader
from fleetlog.record import RunWriter
from fleetlog.recover import recover
from fleetlog.scan import ScanReport, scan_records
from schemas.robot import Pose2D, RobotMode, RobotState
from tests.fleetlog.samples import FLEET, KEYS

T0 = 1_700_000_000_000_000_000


def state(i: int) -> RobotState:
    return RobotState(stamp=i * 0.1, robot_id="r1", pose=Pose2D(x=i * 0.01, y=0.0),
                      speed=0.1, mode=RobotMode.MOVING)


def unfinished_run(path: Path, batches: int, per_batch: int) -> list[int]:
    """Write `batches` flushed batches plus one unflushed one; return bytes after each flush."""
    fh = open(path, "wb")
    w = RunWriter(fh, fleet=FLEET, foxglove=False)
    ends = []
    n = 0
    for _ in range(batches):
        for _ in range(per_batch):
            w.write_sample(KEYS.robot_state("r1"), state(n).to_bytes(), T0 + n)
            n += 1
        w.flush()
        ends.append(fh.tell())
    for _ in range(per_batch):  # never flushed: lost with the process
        w.write_sample(KEYS.robot_state("r1"), state(n).to_bytes(), T0 + n)
        n += 1
    fh.flush()
    fh.close()  # no close(): no summary, no footer
    return ends


def test_cut_mid_chunk_recovers_everything_before_the_cut(tmp_path: Path) -> None:
    """Truncating inside the 4th chunk keeps exactly the 3 complete chunks' messages."""
    run = tmp_path / "cut.mcap"
    ends = unfinished_run(run, batches=4, per_batch=50)
    data = run.read_bytes()
    cut = tmp_path / "cut2.mcap"
    cut.write_bytes(data[: (ends[2] + ends[3]) // 2])  # half-way through chunk 4
    with RunReader(cut) as r:
        assert not r.indexed
        got = [m for _, m in r.messages(model=RobotState)]
        assert r.scan_report.truncated and "runs past the end" in r.scan_report.reason
    assert got == [state(i) for i in range(150)]
    out = tmp_path / "fixed.mcap"
    rep = recover(cut, out)
    assert (rep.messages, rep.orphans, rep.bad_chunks, rep.was_complete) == (150, 0, 0, False)
    assert rep.used_bytes == ends[2]
    with RunReader(out) as r:
        assert r.indexed
        assert [m for _, m in r.messages(model=RobotState)] == got
        assert r.metadata()["antfleet"]["fleet"] == FLEET


def test_every_cut_point_is_readable(tmp_path: Path) -> None:
    """Whatever byte the file ends at, the scan stops cleanly with the messages before it."""
    run = tmp_path / "run.mcap"
    ends = unfinished_run(run, batches=3, per_batch=5)
    data = run.read_bytes()
    last = 0
    for size in range(8, len(data) + 1, 7):
        rep = ScanReport()
        view = tmp_path / "v.mcap"
        view.write_bytes(data[:size])
        with open(view, "rb") as f:
            msgs = sum(1 for r in scan_records(f, rep) if type(r).__name__ == "Message")
        # `ends` are after each chunk's message indexes, so a chunk may be whole a bit earlier.
        complete_chunks = sum(1 for e in ends if e <= size)
        assert msgs % 5 == 0 and msgs >= 5 * complete_chunks and msgs >= last, size
        assert rep.truncated
        last = msgs
    assert last == 15


def test_recover_of_a_complete_file_is_a_copy(tmp_path: Path) -> None:
    """A finished file recovers to the same messages and says it was complete."""
    run = tmp_path / "ok.mcap"
    with open(run, "wb") as fh:
        w = RunWriter(fh, fleet=FLEET)
        for i in range(20):
            w.write_sample(KEYS.robot_state("r1"), state(i).to_bytes(), T0 + i)
        w.close()
    rep = recover(run, tmp_path / "copy.mcap")
    assert rep.was_complete and rep.messages == 20 + 20 + 1  # + tf per state + robot entity
    with RunReader(run) as a, RunReader(tmp_path / "copy.mcap") as b:
        assert [(e.topic, e.data) for e in a.entries()] == [(e.topic, e.data) for e in b.entries()]


def test_cli_reads_a_cut_file_and_names_a_missing_one(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    """`analyze` and `log info` work on a file without footer; a missing file is one line, rc 1."""
    run = tmp_path / "cut.mcap"
    unfinished_run(run, batches=2, per_batch=10)
    assert main(["log", "info", str(run)]) == 0
    assert "no footer: end of file without footer" in capsys.readouterr().out
    assert main(["analyze", str(run)]) == 0
    assert "distance f1 0.190 m" in capsys.readouterr().out  # 20 states 0.01 m apart
    assert main(["analyze", str(tmp_path / "missing.mcap")]) == 1
    assert "missing.mcap: no such file" in capsys.readouterr().err
