"""Mean ± std over seeds, and the IQM with stratified-bootstrap CIs (Agarwal et al., 2021).

``rliable`` itself cannot be used: its dependency ``arch`` 7.2 fails to import with pandas 3, which
this stack has. The protocol is small enough to write with numpy/scipy: scores normalized by the
DMC maximum return, IQM = the 25%-trimmed mean of all run x task scores of an agent, and the CI
from resampling seeds with replacement within each task (stratified), percentile interval.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.stats import trim_mean

# Population std (ddof=0): the DrQ-v2 published curves printed beside ours use it; the paper doesn't say.
STD_DDOF = 0
STD_NAME = "population std (ddof=0)"
DMC_MAX_RETURN = 1000.0  # DMC episodes are 1000 frames with per-frame reward in [0, 1]
BOOTSTRAP_REPS = 2000
BOOTSTRAP_SEED = 0


def mean_std(values: Sequence[float]) -> tuple[float | None, float | None]:
    """Mean and population std; std is None for one value (a spread of one seed means nothing)."""
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return None, None
    return float(x.mean()), (float(x.std(ddof=STD_DDOF)) if x.size > 1 else None)


def iqm(scores: Sequence[float] | np.ndarray, axis: int | None = None) -> float | np.ndarray:
    """Interquartile mean: the mean of the middle 50% (scipy cuts int(0.25 n) scores from each end)."""
    return trim_mean(np.asarray(scores, dtype=float), 0.25, axis=axis)


@dataclass(frozen=True)
class IQMResult:
    iqm: float
    ci_low: float
    ci_high: float
    n_scores: int
    n_tasks: int
    reps: int


def stratified_bootstrap_iqm(
    scores_by_task: Mapping[str, Sequence[float]],
    reps: int = BOOTSTRAP_REPS,
    seed: int = BOOTSTRAP_SEED,
    level: float = 0.95,
) -> IQMResult:
    """IQM over all scores and its percentile CI, resampling seeds within each task independently.

    Each replicate draws, for every task, as many scores as that task has, with replacement from
    that task only; so the task mix is fixed and only seed-to-seed variation enters the CI.
    """
    tasks = sorted(t for t, s in scores_by_task.items() if len(s))
    if not tasks:
        raise ValueError("no scores to aggregate")
    arrays = [np.asarray(scores_by_task[t], dtype=float) for t in tasks]
    rng = np.random.default_rng(seed)
    resampled = np.concatenate([a[rng.integers(0, a.size, size=(reps, a.size))] for a in arrays], axis=1)
    replicates = iqm(resampled, axis=1)
    tail = 100 * (1 - level) / 2
    low, high = np.percentile(replicates, [tail, 100 - tail])
    pooled = np.concatenate(arrays)
    return IQMResult(float(iqm(pooled)), float(low), float(high), pooled.size, len(tasks), reps)
