"""Table 2 as text: ``table2.md`` (one Markdown table per budget, with the notes on units, std and
the reference columns' settings) and ``table2.csv`` (long format), from ``table.Table2``'s values."""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

from shiftnorm.paper import PAPER_TASKS
from shiftnorm.report.budgets import FINAL, Budget, fmt_frames
from shiftnorm.report.published import (
    CURVE_TOLERANCE_FRAMES,
    DRQV2_ACTION_REPEAT,
    DRQV2_DEFAULT_REPLAY,
    DRQV2_REPLAY,
    PAPER_ACTION_REPEAT,
    PAPER_BATCH_SIZE,
    PAPER_DEFAULT_ACTION_REPEAT,
    PAPER_NSTEP,
    Published,
)
from shiftnorm.report.stats import STD_NAME
from shiftnorm.report.table import (
    BUDGET_KEYS,
    CURVE,
    PAPER,
    ActionRepeatNote,
    Cell,
    Table2,
    budget_for,
)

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


def _other_unit(budget: Budget, ars: Sequence[int]) -> str:
    """The budget in the other unit for each action repeat, e.g. '200k frames (AR 2)'."""
    if not ars:
        return "? (action repeat unknown)"
    if budget.unit == "steps":
        return ", ".join(f"{fmt_frames(budget.amount * a)} frames (AR {a})" for a in ars)
    return ", ".join(f"{fmt_frames(budget.amount // a)} steps (AR {a})" for a in ars)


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


def action_repeat_note(note: ActionRepeatNote) -> str:
    """One bullet: where the steps and frames tables read each column of ``note.task``."""
    paper_ar, drq_ar, ours, at = note.paper_ar, note.curve_ar, note.ours, note.curve_frames
    text = (
        f"- {note.task}: the paper (Table 3) uses action repeat {paper_ar}, our runs here "
        f"{', '.join(map(str, ours)) or 'unknown'}, DrQ-v2's curves {drq_ar}. Steps tables: the "
        f"paper's {_amounts(note.steps)} steps are read as {_amounts(at)} frames (steps x {paper_ar}); our "
        "cells are at steps x each run's own action repeat (the `in frames` column); the DrQ-v2 "
        f"column is read at the same {_amounts(at)} frames, which are "
        f"{_amounts([f // drq_ar for f in at])} of DrQ-v2's own steps: equal frames, not equal steps."
    )
    if note.no_curve_point:
        text += (
            f" `data/drqv2_published.csv` has no DrQ-v2 point within "
            f"{fmt_frames(CURVE_TOLERANCE_FRAMES)} frames before "
            f"{', '.join(map(fmt_frames, note.no_curve_point))}, so those cells show —."
        )
    frames = note.frames
    at_ours = [f"{_amounts([f // a for f in frames])} steps at our action repeat {a}" for a in ours]
    text += (
        f" Frames tables (ours and DrQ-v2's curve at the same frames): {_amounts(frames)} frames are "
        + "".join(f"{t} and " for t in at_ours)
        + f"{_amounts([f // drq_ar for f in frames])} steps on DrQ-v2's curve (action repeat {drq_ar})."
    )
    return text


def reference_notes(table: Table2) -> list[str]:
    """Which settings each reference column was trained with; ours are in each run's ``run/`` config."""
    lines = ["Reference columns and the settings behind them (our runs: the composed config in `run/`):"]
    if table.paper_agents:
        lines.append(f"- `<agent> (paper)` columns: {paper_settings_line()}.")
    lines.append(f"- `DrQ-v2 published curve` column: {drqv2_settings_line()}.")
    return [*lines, *(action_repeat_note(n) for n in table.action_repeat_notes), ""]


def _row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"


def table2_markdown(table: Table2) -> str:
    """All budgets of Table 2 as Markdown tables (one per budget), with notes on units and std."""
    lines = [
        f"Mean ± {STD_NAME} over seeds of the evaluation return (mean over the evaluation episodes).",
        "Budgets come in both units: env **frames** and env **steps** (agent steps; 1 step = action",
        "repeat frames, so 500k steps at action repeat 2 = 1M frames). The paper's Table 2 says",
        '"100K/500K steps"; its DrQ-v2 numbers match DrQ-v2\'s published curves at about 2x the frames,',
        "so the paper's numbers are printed beside, and compared against, the **steps** tables only.",
        'The training runs read F.1\'s "every 20000 environment steps" in the same unit: an evaluation',
        "every 20000 steps (40000 frames at action repeat 2) unless a run's `eval_every_frames` differs.",
        "`*`: the value is the last evaluation before the budget (at most one eval interval earlier, and",
        "the run reached the budget); without `*` it is the evaluation at exactly the budget. A missing",
        "cell says why; nothing is filled in or extrapolated.",
        "",
        *reference_notes(table),
    ]
    for key in BUDGET_KEYS:
        budget = budget_for(key)
        if budget is None:
            lines += ["### Final: each complete run's last evaluation (frame stated)", ""]
            header = ["task", *(f"{a} (ours)" for a in table.agents)]
        else:
            lines += [f"### {budget.label}", ""]
            other = "in frames" if budget.unit == "steps" else "in steps"
            header = ["task", other]
            for a in table.agents:
                header.append(f"{a} (ours)")
                if budget.unit == "steps" and a in table.paper_agents:
                    header.append(f"{a} (paper)")
            curve_note = "at steps x paper AR" if budget.unit == "steps" else "same frames"
            header.append(f"DrQ-v2 published curve ({curve_note})")
        lines += [_row(header), _row(["---"] * len(header))]
        for task in table.tasks:
            row = [task]
            if budget is not None:
                row.append(_other_unit(budget, table.action_repeats[task]))
            for a in table.agents:
                row.append(format_cell(table.cells[a, task, key]))
                if budget is not None and budget.unit == "steps" and a in table.paper_agents:
                    row.append(_published(table.reference(PAPER, a, task, budget)))
            if budget is not None:
                row.append(_published(table.reference(CURVE, "drqv2", task, budget), with_frames=True))
            lines.append(_row(row))
        lines.append("")
    return "\n".join(lines)


def _num(x: float | None) -> str:
    return "" if x is None else repr(round(x, 6))


_REFERENCE_NOTES = {
    PAPER: "ShiftNorm paper Table 2 (Table 3 settings: {})",
    CURVE: "DrQ-v2 published curve (facebookresearch/drqv2 settings: {})",
}


def table2_rows(table: Table2) -> list[dict[str, str]]:
    """Long format: ours (every cell), the paper's Table 2 and the DrQ-v2 curves, for the profile's tasks."""
    rows = []
    for (agent, task, key), c in table.cells.items():
        budget = budget_for(key)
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
    for r in table.references:
        rows.append(
            {
                "source": r.source,
                "agent": r.agent,
                "task": r.task,
                "budget": r.budget.key,
                "unit": r.budget.unit,
                "amount": str(r.budget.amount),
                "budget_frames": str(r.budget_frames),
                "mean": _num(r.value.mean),
                "std": _num(r.value.std),
                "n": str(r.value.n or ""),
                "n_planned": "",
                "eval_frames": "",
                "note": _REFERENCE_NOTES[r.source].format(r.settings),
            }
        )
    return rows


def write_table2(out: Path, table: Table2) -> tuple[Path, Path]:
    """``table2.md`` and ``table2.csv`` in ``out``."""
    md, csv_path = out / "table2.md", out / "table2.csv"
    md.write_text(f"# Table 2 — profile `{table.profile}`\n\n" + table2_markdown(table))
    with csv_path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CSV_COLUMNS)
        writer.writeheader()
        writer.writerows(table2_rows(table))
    return md, csv_path
