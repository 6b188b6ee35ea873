"""Table 2: mean ± std over seeds per agent x task at each budget, beside the published numbers."""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from shiftnorm.report.budgets import BUDGETS, FINAL, Budget, Lookup, final_value, fmt_frames, value_at
from shiftnorm.report.params import Profile
from shiftnorm.report.published import (
    CURVE_TOLERANCE_FRAMES,
    DRQV2_ACTION_REPEAT,
    DRQV2_DEFAULT_REPLAY,
    DRQV2_REPLAY,
    PAPER_ACTION_REPEAT,
    PAPER_AGENTS,
    PAPER_BATCH_SIZE,
    PAPER_DEFAULT_ACTION_REPEAT,
    PAPER_NSTEP,
    PAPER_TASKS,
    Published,
    drqv2_curve_at,
    drqv2_settings,
    paper_action_repeat,
    paper_settings,
    paper_table2,
)
from shiftnorm.report.runs import MISSING, Run
from shiftnorm.report.stats import STD_NAME, mean_std

BUDGET_KEYS = (*(b.key for b in BUDGETS), FINAL)
CSV_COLUMNS = (
    "source",
    "agent",
    "task",
    "budget",
    "unit",
    "amount",
    "budget_frames",
    "mean",
    "std",
    "n",
    "n_planned",
    "eval_frames",
    "note",
)


@dataclass(frozen=True)
class Cell:
    """One agent x task x budget: the seeds counted, their values, and the seeds that are not."""

    agent: str
    task: str
    budget: str  # a Budget.key or FINAL
    seeds: tuple[int, ...]
    values: tuple[float, ...]
    eval_frames: tuple[int, ...]  # the evaluation each value comes from
    exact: tuple[bool, ...]
    budget_frames: tuple[int, ...]  # the budget in frames under the counted runs' action repeats
    missing: tuple[tuple[int, str], ...]  # (seed, reason)
    n_planned: int

    @property
    def n(self) -> int:
        return len(self.values)

    @property
    def mean(self) -> float | None:
        return mean_std(self.values)[0]

    @property
    def std(self) -> float | None:
        return mean_std(self.values)[1]


def _cell(agent: str, task: str, key: str, runs: Sequence[Run], budget: Budget | None) -> Cell:
    counted: list[tuple[Run, Lookup]] = []
    missing: list[tuple[int, str]] = []
    for run in runs:
        found = value_at(run, budget) if budget is not None else final_value(run)
        if found.value is None:
            missing.append((run.seed, found.reason))
        else:
            counted.append((run, found))
    targets = sorted({budget.frames(r.action_repeat) for r, _ in counted}) if budget else []
    return Cell(
        agent,
        task,
        key,
        tuple(r.seed for r, _ in counted),
        tuple(f.value for _, f in counted),
        tuple(f.frame for _, f in counted),
        tuple(f.exact for _, f in counted),
        tuple(targets),
        tuple(missing),
        len(runs),
    )


def build_cells(profile: Profile, runs: Sequence[Run]) -> dict[tuple[str, str, str], Cell]:
    """(agent, task, budget key) -> Cell, for every agent x task of the profile and every budget."""
    budgets: dict[str, Budget | None] = {b.key: b for b in BUDGETS} | {FINAL: None}
    cells = {}
    for agent in profile.agents:
        for task in profile.tasks:
            group = [r for r in runs if r.agent == agent and r.task == task]
            for key, budget in budgets.items():
                cells[agent, task, key] = _cell(agent, task, key, group, budget)
    return cells


def group_reasons(missing: Sequence[tuple[int, str]]) -> str:
    """'s1, s2: reached 4,000 frames < 200,000; s3: no run folder'."""
    by_reason: dict[str, list[int]] = {}
    for seed, reason in missing:
        by_reason.setdefault(reason, []).append(seed)
    return "; ".join(f"{', '.join(f's{s}' for s in seeds)}: {reason}" for reason, seeds in by_reason.items())


def _pm(mean: float | None, std: float | None) -> str:
    if mean is None:
        return "—"
    return f"{mean:.0f} ± {std:.0f}" if std is not None else f"{mean:.0f}"


def format_cell(cell: Cell) -> str:
    """'783 ± 43', '783 ± 43* (n=2/3; s3: ...)', 'missing (s1, s2: reached 4,000 frames < 200,000)'."""
    if cell.n == 0:
        return f"missing ({group_reasons(cell.missing)})"
    text = _pm(cell.mean, cell.std) + ("" if all(cell.exact) else "*")
    if cell.budget == FINAL:
        lo, hi = min(cell.eval_frames), max(cell.eval_frames)
        text += f" @{fmt_frames(lo)}" + ("" if lo == hi else f"–{fmt_frames(hi)}")
    if cell.missing:
        text += f" (n={cell.n}/{cell.n_planned}; {group_reasons(cell.missing)})"
    elif cell.n == 1:
        text += " (n=1)"
    return text


def _published(p: Published | None, with_frames: bool = False) -> str:
    if p is None:
        return "—"
    extra = [f"n={p.n}"] if p.n else []
    if with_frames and p.frames is not None:
        extra.append(f"@{fmt_frames(p.frames)}")
    return _pm(p.mean, p.std) + (f" ({', '.join(extra)})" if extra else "")


def _task_action_repeats(profile: Profile, runs: Sequence[Run], task: str) -> list[int]:
    ars = sorted({r.action_repeat for r in runs if r.task == task and r.state != MISSING})
    if ars:
        return ars
    configured = profile.task_action_repeat(task)
    return [configured] if configured else []


def _other_unit(budget: Budget, ars: list[int]) -> str:
    """The budget in the other unit for each action repeat, e.g. '200k frames (AR 2)'."""
    if not ars:
        return "? (action repeat unknown)"
    if budget.unit == "steps":
        return ", ".join(f"{fmt_frames(budget.amount * a)} frames (AR {a})" for a in ars)
    return ", ".join(f"{fmt_frames(budget.amount // a)} steps (AR {a})" for a in ars)


def _paper(agent: str, task: str, budget: Budget) -> Published | None:
    return paper_table2().get((agent, task, budget.amount)) if budget.unit == "steps" else None


def _curve_frames(task: str, budget: Budget) -> int:
    return budget.amount * paper_action_repeat(task) if budget.unit == "steps" else budget.amount


def paper_settings_line() -> str:
    ars = ", ".join(f"{t} {a}" for t, a in PAPER_ACTION_REPEAT.items())
    return (
        f"ShiftNorm paper Table 2 (Table 3 settings: batch {PAPER_BATCH_SIZE}, n-step {PAPER_NSTEP}, "
        f"action repeat {PAPER_DEFAULT_ACTION_REPEAT}, {ars})"
    )


def drqv2_settings_line() -> str:
    # grouped by setting so the line lists only the curves' tasks that leave DrQ-v2's defaults
    groups: dict[tuple[int, int], list[str]] = {}
    for task in PAPER_TASKS:
        if task in DRQV2_REPLAY:
            groups.setdefault(DRQV2_REPLAY[task], []).append(task)
    special = "; ".join(f"{'/'.join(ts)} at batch {b}, n-step {n}" for (b, n), ts in groups.items())
    batch, nstep = DRQV2_DEFAULT_REPLAY
    return (
        f"DrQ-v2 published curves (DrQ-v2's repository settings: action repeat {DRQV2_ACTION_REPEAT} for "
        f"every task including {', '.join(PAPER_ACTION_REPEAT)}; {special}; batch {batch}, n-step {nstep} "
        "elsewhere)"
    )


def _amounts(values: Sequence[int]) -> str:
    return " / ".join(fmt_frames(v) for v in values)


def action_repeat_notes(profile: Profile, runs: Sequence[Run]) -> list[str]:
    """One bullet per profile task whose action repeat differs between the paper and DrQ-v2's curves.

    The steps tables read DrQ-v2's curve at steps x the *paper's* action repeat (``_curve_frames``), so
    for such a task that column sits at the paper's frames but at a different number of DrQ-v2 steps.
    """
    steps_budgets = [b for b in BUDGETS if b.unit == "steps"]
    steps = [b.amount for b in steps_budgets]
    frames = [b.amount for b in BUDGETS if b.unit == "frames"]
    notes = []
    for task in profile.tasks:
        paper_ar, drq_ar = paper_action_repeat(task), DRQV2_ACTION_REPEAT
        if paper_ar == drq_ar:
            continue
        ours = _task_action_repeats(profile, runs, task)
        at = [_curve_frames(task, b) for b in steps_budgets]  # where the steps tables read the curve
        absent = [f for f in at if drqv2_curve_at(task, f) is None]
        text = (
            f"- {task}: the paper (Table 3) uses action repeat {paper_ar}, our runs here "
            f"{', '.join(map(str, ours)) or 'unknown'}, DrQ-v2's curves {drq_ar}. Steps tables: the "
            f"paper's {_amounts(steps)} steps are read as {_amounts(at)} frames (steps x {paper_ar}); our "
            "cells are at steps x each run's own action repeat (the `in frames` column); the DrQ-v2 "
            f"column is read at the same {_amounts(at)} frames, which are "
            f"{_amounts([f // drq_ar for f in at])} of DrQ-v2's own steps: equal frames, not equal steps."
        )
        if absent:
            text += (
                f" `data/drqv2_published.csv` has no DrQ-v2 point within "
                f"{fmt_frames(CURVE_TOLERANCE_FRAMES)} frames before {', '.join(map(fmt_frames, absent))}, "
                "so those cells show —."
            )
        at_ours = [f"{_amounts([f // a for f in frames])} steps at our action repeat {a}" for a in ours]
        text += (
            f" Frames tables (ours and DrQ-v2's curve at the same frames): {_amounts(frames)} frames are "
            + "".join(f"{t} and " for t in at_ours)
            + f"{_amounts([f // drq_ar for f in frames])} steps on DrQ-v2's curve (action repeat {drq_ar})."
        )
        notes.append(text)
    return notes


def reference_notes(profile: Profile, runs: Sequence[Run]) -> list[str]:
    """Which settings each reference column was trained with; ours are in each run's ``run/`` config."""
    lines = ["Reference columns and the settings behind them (our runs: the composed config in `run/`):"]
    if any(a in PAPER_AGENTS for a in profile.agents):
        lines.append(f"- `<agent> (paper)` columns: {paper_settings_line()}.")
    lines.append(f"- `DrQ-v2 published curve` column: {drqv2_settings_line()}.")
    return [*lines, *action_repeat_notes(profile, runs), ""]


def _row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"


def table2_markdown(profile: Profile, runs: Sequence[Run], cells: dict[tuple[str, str, str], Cell]) -> str:
    """All budgets of Table 2 as Markdown tables (one per budget), with notes on units and std."""
    paper_agents = [a for a in profile.agents if a in PAPER_AGENTS]
    lines = [
        f"Mean ± {STD_NAME} over seeds of the evaluation return (mean over the evaluation episodes).",
        "Budgets come in both units: env **frames** and env **steps** (agent steps; 1 step = action",
        "repeat frames, so 500k steps at action repeat 2 = 1M frames). The paper's Table 2 says",
        '"100K/500K steps"; its DrQ-v2 numbers match DrQ-v2\'s published curves at about 2x the frames,',
        "so the paper's numbers are printed beside, and compared against, the **steps** tables only.",
        "`*`: the value is the last evaluation before the budget (at most one eval interval earlier, and",
        "the run reached the budget); without `*` it is the evaluation at exactly the budget. A missing",
        "cell says why; nothing is filled in or extrapolated.",
        "",
        *reference_notes(profile, runs),
    ]
    for key in BUDGET_KEYS:
        budget = next((b for b in BUDGETS if b.key == key), None)
        if budget is None:
            lines += ["### Final: each complete run's last evaluation (frame stated)", ""]
            header = ["task", *(f"{a} (ours)" for a in profile.agents)]
        else:
            lines += [f"### {budget.label}", ""]
            other = "in frames" if budget.unit == "steps" else "in steps"
            header = ["task", other]
            for a in profile.agents:
                header.append(f"{a} (ours)")
                if budget.unit == "steps" and a in paper_agents:
                    header.append(f"{a} (paper)")
            curve_note = "at steps x paper AR" if budget.unit == "steps" else "same frames"
            header.append(f"DrQ-v2 published curve ({curve_note})")
        lines += [_row(header), _row(["---"] * len(header))]
        for task in profile.tasks:
            row = [task]
            if budget is not None:
                row.append(_other_unit(budget, _task_action_repeats(profile, runs, task)))
            for a in profile.agents:
                row.append(format_cell(cells[a, task, key]))
                if budget is not None and budget.unit == "steps" and a in paper_agents:
                    row.append(_published(_paper(a, task, budget)))
            if budget is not None:
                row.append(_published(drqv2_curve_at(task, _curve_frames(task, budget)), with_frames=True))
            lines.append(_row(row))
        lines.append("")
    return "\n".join(lines)


def _num(x: float | None) -> str:
    return "" if x is None else repr(round(x, 6))


def table2_rows(profile: Profile, cells: dict[tuple[str, str, str], Cell]) -> list[dict[str, str]]:
    """Long format: ours (every cell), the paper's Table 2 and the DrQ-v2 curves, for the profile's tasks."""
    rows = []
    for (agent, task, key), c in cells.items():
        budget = next((b for b in BUDGETS if b.key == key), None)
        notes = ([] if all(c.exact) else ["* value(s) from the last eval before the budget"]) + (
            [group_reasons(c.missing)] if c.missing else []
        )
        rows.append(
            {
                "source": "ours",
                "agent": agent,
                "task": task,
                "budget": key,
                "unit": budget.unit if budget else FINAL,
                "amount": str(budget.amount) if budget else "",
                "budget_frames": ";".join(map(str, c.budget_frames)),
                "mean": _num(c.mean),
                "std": _num(c.std),
                "n": str(c.n),
                "n_planned": str(c.n_planned),
                "eval_frames": ";".join(map(str, c.eval_frames)),
                "note": "; ".join(notes),
            }
        )
    for task in profile.tasks:
        for budget in BUDGETS:
            paper_note = f"ShiftNorm paper Table 2 (Table 3 settings: {paper_settings(task)})"
            published = [(a, _paper(a, task, budget), "paper", paper_note) for a in PAPER_AGENTS]
            curve = drqv2_curve_at(task, _curve_frames(task, budget))
            curve_note = f"DrQ-v2 published curve (facebookresearch/drqv2 settings: {drqv2_settings(task)})"
            published.append(("drqv2", curve, "drqv2_published", curve_note))
            for agent, p, source, note in published:
                if p is None:
                    continue
                frames = p.frames if p.frames is not None else _curve_frames(task, budget)
                rows.append(
                    {
                        "source": source,
                        "agent": agent,
                        "task": task,
                        "budget": budget.key,
                        "unit": budget.unit,
                        "amount": str(budget.amount),
                        "budget_frames": str(frames),
                        "mean": _num(p.mean),
                        "std": _num(p.std),
                        "n": str(p.n or ""),
                        "n_planned": "",
                        "eval_frames": "",
                        "note": note,
                    }
                )
    return rows


def write_table2(
    out: Path, profile: Profile, runs: Sequence[Run], cells: dict[tuple[str, str, str], Cell]
) -> tuple[Path, Path]:
    """``table2.md`` and ``table2.csv`` in ``out``."""
    md, csv_path = out / "table2.md", out / "table2.csv"
    md.write_text(f"# Table 2 — profile `{profile.name}`\n\n" + table2_markdown(profile, runs, cells))
    with csv_path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CSV_COLUMNS)
        writer.writeheader()
        writer.writerows(table2_rows(profile, cells))
    return md, csv_path
