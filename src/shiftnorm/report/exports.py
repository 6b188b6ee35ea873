"""Machine-readable outputs: ``curves.csv`` (DVC plot overlay) and ``summary.json`` (DVC metrics)."""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from shiftnorm.pipeline.grid import Profile
from shiftnorm.report.iqm import IQMRow
from shiftnorm.report.runs import COMPLETE, MISSING, PARTIAL, Run
from shiftnorm.report.stats import STD_NAME
from shiftnorm.report.table import Cell

CURVE_COLUMNS = ("run", "agent", "task", "seed", "frame", "env_step", "episode_reward")


def write_curves_csv(path: Path, runs: Sequence[Run]) -> None:
    """Every evaluation of every planned run (partial runs included, up to where they stopped)."""
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(CURVE_COLUMNS)
        for r in runs:
            for frame, ret in zip(r.eval_frames, r.eval_returns, strict=True):
                writer.writerow(
                    [r.name, r.agent, r.task, r.seed, int(frame), int(frame) // r.action_repeat, ret]
                )


def run_counts(runs: Sequence[Run]) -> dict[str, int]:
    return {
        "planned": len(runs),
        COMPLETE: sum(r.state == COMPLETE for r in runs),
        PARTIAL: sum(r.state == PARTIAL for r in runs),
        MISSING: sum(r.state == MISSING for r in runs),
    }


def summary(
    profile: Profile, runs: Sequence[Run], cells: dict[tuple[str, str, str], Cell], iqm_rows: Sequence[IQMRow]
) -> dict[str, Any]:
    """Nested by agent / task / budget so ``dvc metrics show`` flattens it into readable keys."""
    table: dict[str, Any] = {}
    for (agent, task, key), c in cells.items():
        table.setdefault(agent, {}).setdefault(task, {})[key] = {
            "mean": c.mean,
            "std": c.std,
            "n": c.n,
            "n_planned": c.n_planned,
        }
    iqm: dict[str, Any] = {}
    for r in iqm_rows:
        iqm.setdefault(r.agent, {})[r.budget] = {
            "iqm": r.result.iqm,
            "ci_low": r.result.ci_low,
            "ci_high": r.result.ci_high,
            "n_scores": r.result.n_scores,
        }
    return {
        "profile": profile.name,
        "std": STD_NAME,
        "runs": run_counts(runs),
        "table2": table,
        "iqm": iqm,
    }


def write_summary_json(path: Path, data: dict[str, Any]) -> None:
    path.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n")
