"""Table 2, IQM with bootstrap CIs, curves and a Markdown page from the runs (``shiftnorm-report``)."""

from __future__ import annotations


class ReportError(ValueError):
    """Bad input (params.yaml, a run file, a path): one line naming the bad path or key."""
