"""Exception tree of the fleetlog package."""

from __future__ import annotations


class FleetLogError(Exception):
    """Base of every error raised while recording, reading or analysing a run."""


class LogFormatError(FleetLogError):
    """A file is not an MCAP file, or not one this package can read; names the file."""


class RecorderError(FleetLogError):
    """The recorder cannot write its file or was misused (e.g. written after close)."""


class AnalysisError(FleetLogError):
    """A run cannot be analysed as asked (e.g. no robot states, bad export directory)."""


__all__ = ["AnalysisError", "FleetLogError", "LogFormatError", "RecorderError"]
