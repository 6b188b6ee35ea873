"""The run grid of a profile, read from the composed pipeline config (``params.yaml``).

The rules live in ``shiftnorm.pipeline.grid`` (the pipeline reads the same file by them); here its errors
become ReportError, which the report CLI turns into one line and exit code 2.
"""

from __future__ import annotations

from pathlib import Path

from shiftnorm.pipeline import grid
from shiftnorm.pipeline.grid import Profile
from shiftnorm.report import ReportError

__all__ = ["Profile", "load_profile"]


def load_profile(path: Path) -> Profile:
    """Profile name, agents, tasks and seeds from ``path``; ReportError naming the bad key otherwise."""
    try:
        return grid.load_profile(path)
    except grid.ProfileError as exc:
        raise ReportError(str(exc)) from None
