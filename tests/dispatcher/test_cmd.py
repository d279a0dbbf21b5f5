"""`antfleet dispatcher` argument checks: one line on stderr, exit 1."""

from __future__ import annotations

import pytest

from antfleet.cli import main


def test_bad_speed_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    """A non-positive --speed is named in a one-line error."""
    assert main(["dispatcher", "--speed", "0"]) == 1
    assert "--speed must be in (0, 1000]" in capsys.readouterr().err


def test_missing_config_file(capsys: pytest.CaptureFixture[str], tmp_path) -> None:  # type: ignore[no-untyped-def]
    """A config path that does not exist is reported with the path."""
    missing = tmp_path / "nope.toml"
    assert main(["dispatcher", "--config", str(missing)]) == 1
    assert "nope.toml" in capsys.readouterr().err
