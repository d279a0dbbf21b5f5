"""One exit-code table for every command: 0 ok, 1 input, 2 refused, 3 unreachable/timed out."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from antfleet.cli import EXIT_INPUT, EXIT_UNREACHABLE, main
from tests.procs import REPO, endpoint, free_port

# Loopback with nothing listening: the client's connect timeout is all the wait.
CLIENT_TIMEOUT_S = 1.0
# Interpreter start, imports and zenoh's own setup come on top of the timeout; a loaded
# 2-core machine has taken up to ~8 s for them, so the bound checks "fails fast, not
# never", not a latency.
START_UP_ALLOWANCE_S = 30.0


def _run(*args: str) -> tuple[int, str, float]:
    t0 = time.monotonic()
    res = subprocess.run([sys.executable, "-m", "antfleet", *args], cwd=REPO,
                         capture_output=True, text=True, timeout=120)
    return res.returncode, res.stdout + res.stderr, time.monotonic() - t0


@pytest.mark.parametrize("cmd", [
    ["status"],
    ["cancel", "o-1"],
    ["submit", "--task", "s01", "--window", "0", "60"],
    ["submit", "--task", "s01", "--window", "0", "60", "--wait"],
])
def test_client_without_router_exits_3_within_its_timeout(cmd: list[str]) -> None:
    """With no router, each client command says so and exits 3 instead of hanging."""
    ep = endpoint(free_port())
    code, out, took = _run(*cmd, "--connect", ep, "--timeout", str(CLIENT_TIMEOUT_S))
    assert code == EXIT_UNREACHABLE, out
    assert f"no router at {ep}" in out and "is antfleet up running?" in out, out
    assert took < CLIENT_TIMEOUT_S + START_UP_ALLOWANCE_S


def test_up_joining_a_missing_router_exits_3() -> None:
    """`up --connect` to nothing: exit 3 with the same message, and no fleet started."""
    ep = endpoint(free_port())
    code, out, _ = _run("up", "--connect", ep, "--quiet")
    assert code == EXIT_UNREACHABLE and f"no router at {ep}" in out, out


@pytest.mark.parametrize("argv", [
    ["no-such-command"],
    ["status", "--no-such-flag"],
    ["plan", "--time-limit", "x"],
    [],
])
def test_usage_errors_exit_1(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    """A usage error is exit 1 for every command (argparse's own 2 means 'refused' here)."""
    assert main(argv) == EXIT_INPUT


def _commands() -> list[str]:
    import argparse

    from antfleet.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sorted(sub.choices)


@pytest.mark.parametrize("command", _commands())
def test_every_command_exits_1_on_a_bad_flag_and_0_on_help(
        command: str, capsys: pytest.CaptureFixture[str]) -> None:
    """The same codes for every command: a usage error is 1, --help is 0."""
    assert main([command, "--no-such-flag"]) == EXIT_INPUT
    assert main([command, "--help"]) == 0


def test_help_exits_0() -> None:
    assert main(["status", "--help"]) == 0


def test_invalid_order_file_is_one_line_per_field(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """submit of a bad order prints tidy `field: problem` lines (no pydantic dump), exit 1."""
    bad = tmp_path / "o.json"
    bad.write_text(json.dumps({"order_id": "o 1", "tasks": [
        {"task_id": "t", "station": "s01", "window": {"earliest": 9, "latest": 1}}]}))
    assert main(["submit", str(bad), "--connect", endpoint(free_port())]) == EXIT_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2, err
    assert err[0].startswith("antfleet submit: order_id:")
    assert err[1].startswith("antfleet submit: tasks.0.window:") and "must be <=" in err[1]
    assert not any("pydantic" in line for line in err)


def test_window_backwards_on_the_command_line(capsys: pytest.CaptureFixture[str]) -> None:
    """`--window 9 1` is an input error naming the window, before any bus is touched."""
    assert main(["submit", "--task", "s01", "--window", "9", "1",
                 "--connect", endpoint(free_port())]) == EXIT_INPUT
    err = capsys.readouterr().err
    assert "earliest (9) must be <= latest (1)" in err and "errors.pydantic.dev" not in err


def test_not_json_is_exit_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "o.json"
    bad.write_text("{")
    assert main(["submit", str(bad)]) == EXIT_INPUT
    assert "not valid JSON" in capsys.readouterr().err


def _parsers() -> list[argparse.ArgumentParser]:
    from antfleet.cli import build_parser

    out, todo = [], [build_parser()]
    while todo:
        p = todo.pop()
        out.append(p)
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                todo.extend(a.choices.values())
    return out


def test_every_option_states_its_default() -> None:
    """`--help` of every command says what each option does when it is not given."""
    missing = []
    for parser in _parsers():
        for action in parser._actions:
            if not action.option_strings or isinstance(
                    action, argparse._HelpAction | argparse._VersionAction):
                continue
            text = parser._get_formatter()._expand_help(action)  # what --help prints
            if "default" not in text:
                missing.append(f"{parser.prog} {action.option_strings[0]}")
    assert missing == []
