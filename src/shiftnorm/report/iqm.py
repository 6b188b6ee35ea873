"""IQM of normalized scores per agent and budget, from the Table 2 cells (same runs counted)."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

from shiftnorm.pipeline.grid import Profile
from shiftnorm.report.stats import (
    BOOTSTRAP_REPS,
    BOOTSTRAP_SEED,
    DMC_MAX_RETURN,
    IQMResult,
    stratified_bootstrap_iqm,
)
from shiftnorm.report.table import BUDGET_KEYS, Cell

IQM_COLUMNS = ("agent", "budget", "iqm", "ci_low", "ci_high", "n_scores", "n_tasks", "n_planned", "reps")


@dataclass(frozen=True)
class IQMRow:
    agent: str
    budget: str
    result: IQMResult
    n_planned: int  # runs planned for this agent (tasks x seeds)


def compute_iqm(
    profile: Profile,
    cells: dict[tuple[str, str, str], Cell],
    reps: int = BOOTSTRAP_REPS,
    seed: int = BOOTSTRAP_SEED,
) -> list[IQMRow]:
    """One row per agent x budget that has at least one score; scores are returns / 1000."""
    rows = []
    for agent in profile.agents:
        for key in BUDGET_KEYS:
            by_task = {t: [v / DMC_MAX_RETURN for v in cells[agent, t, key].values] for t in profile.tasks}
            if not any(by_task.values()):
                continue
            result = stratified_bootstrap_iqm(by_task, reps=reps, seed=seed)
            rows.append(IQMRow(agent, key, result, len(profile.tasks) * len(profile.seeds)))
    return rows


def write_iqm_csv(path: Path, rows: list[IQMRow]) -> None:
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(IQM_COLUMNS)
        for r in rows:
            res = r.result
            writer.writerow(
                [r.agent, r.budget, f"{res.iqm:.6f}", f"{res.ci_low:.6f}", f"{res.ci_high:.6f}"]
                + [res.n_scores, res.n_tasks, r.n_planned, res.reps]
            )


def iqm_markdown(rows: list[IQMRow]) -> str:
    if not rows:
        return "No agent has a score at any budget yet, so there is no IQM.\n"
    lines = [
        "| agent | budget | IQM | 95% CI | scores (of planned) | tasks |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        res = r.result
        lines.append(
            f"| {r.agent} | {r.budget} | {res.iqm:.3f} | [{res.ci_low:.3f}, {res.ci_high:.3f}] "
            f"| {res.n_scores} of {r.n_planned} | {res.n_tasks} |"
        )
    return "\n".join(lines) + "\n"
