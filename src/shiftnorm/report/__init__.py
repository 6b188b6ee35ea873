"""``shiftnorm-report``: Table 2, IQM with bootstrap CIs, learning-curve figures and one Markdown page
from the run folders of a pipeline profile (``results/<profile>/<agent>-<task>-s<seed>/``).

The run list always comes from ``params.yaml`` (profile.agents x tasks x seeds), never from what lies
in ``results/``: missing and partial runs are reported as such, never filled in or extrapolated.
"""

from __future__ import annotations


class ReportError(ValueError):
    """Bad input (params.yaml, a run file, a path): one line naming the bad path or key."""
