"""``README.md``: the one page with the run list, Table 2, the IQM, the figures and what is missing."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from shiftnorm.pipeline.grid import Profile
from shiftnorm.report.budgets import fmt_frames
from shiftnorm.report.environments import environment_section
from shiftnorm.report.exports import run_counts
from shiftnorm.report.figures import ABLATION_LABELS, ABLATION_VARIANTS, shift_drift_note
from shiftnorm.report.iqm import IQMRow, iqm_markdown
from shiftnorm.report.runs import COMPLETE, MISSING, SHIFT_AGENTS, Run
from shiftnorm.report.stats import BOOTSTRAP_SEED, DMC_MAX_RETURN, STD_NAME
from shiftnorm.report.table import Table2
from shiftnorm.report.table_render import table2_markdown

MLFLOW_UI = "http://127.0.0.1:5000"  # where `mlflow ui` serves by default


def _mlflow_link(run: Run) -> str:
    """``, [MLflow run](<ui>/#/experiments/<id>/runs/<id>)`` when the ids are known, else ``""``."""
    if run.run_id is None or run.experiment_id is None:
        return ""
    return f", [MLflow run]({MLFLOW_UI}/#/experiments/{run.experiment_id}/runs/{run.run_id})"


def _run_row(r: Run) -> str:
    if r.state == MISSING:
        return f"| {r.name} | — | **missing** | — | — | 0 | — | {r.note} |"
    last = r.last_eval
    last_text = f"{last[1]:.1f} @{fmt_frames(last[0])}" if last else "—"
    state = r.state if r.state == COMPLETE else f"**{r.state}**"
    return (
        f"| {r.name} | {r.status} | {state} | {r.frames:,} / {r.num_train_frames:,} | {r.action_repeat} "
        f"| {len(r.eval_frames)} | {last_text} | {r.note} |"
    )


def render_page(
    profile: Profile,
    runs: Sequence[Run],
    table: Table2,
    iqm_rows: Sequence[IQMRow],
    params_path: Path,
    runs_dir: Path,
    ablation_png: str | None,
    shift_pngs: Sequence[tuple[Run, str]],
    reps: int,
    strip_pngs: Sequence[tuple[Run, str]] = (),
) -> str:
    counts = run_counts(runs)
    out = [
        f"# ShiftNorm report — profile `{profile.name}`",
        "",
        f"Made by `shiftnorm-report` from `{params_path}` and `{runs_dir}/`. Machine-readable:",
        "[table2.csv](table2.csv), [iqm.csv](iqm.csv), [curves.csv](curves.csv),",
        "[summary.json](summary.json).",
        "",
        "## Runs",
        "",
        f"Planned (from params.yaml, profile.agents × tasks × seeds): {len(profile.agents)} agents "
        f"({', '.join(profile.agents)}) × {len(profile.tasks)} tasks ({', '.join(profile.tasks)}) × "
        f"{len(profile.seeds)} seeds ({', '.join(map(str, profile.seeds))}) = **{counts['planned']} runs: "
        f"{counts['complete']} complete, {counts['partial']} partial, {counts['missing']} missing.**",
        "",
        "| run | status | state | frames reached / planned | action repeat | evals | last eval | note |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
        *(_run_row(r) for r in runs),
        "",
        *environment_section(runs),
        "## Table 2",
        "",
        table2_markdown(table),
        "## IQM with 95% stratified-bootstrap CIs",
        "",
        "rliable's protocol (Agarwal et al., 2021), implemented with numpy/scipy (rliable's dependency",
        "arch fails to import with pandas 3): each run's return at the budget is divided by",
        f"{DMC_MAX_RETURN:.0f} (DMC's maximum return); IQM = the interquartile (25%-trimmed) mean of all",
        f"run × task scores of an agent; CI: {reps} bootstrap replicates, each resampling seeds with",
        f"replacement independently within each task, percentile interval (rng seed {BOOTSTRAP_SEED}).",
        "Only the runs counted in Table 2 enter; the scores column says how many of the planned runs",
        "that is.",
        "",
        iqm_markdown(list(iqm_rows)),
        "## Figures",
        "",
        "### Learning curves (Figure 2 style)",
        "",
        f"Mean ± {STD_NAME} over each agent's complete runs vs env frames; partial runs are drawn as dashed",
        "lines of their own, up to where they stopped, and are not in the mean. Black crosses: DrQ-v2's",
        "published curve (at its own action repeat) where the profile has drqv2, within the frames reached.",
        "",
        "![learning curves](figures/learning_curves.png)",
        "",
        "### Ablation of the shift loss (Figure 3 style, F.5)",
        "",
    ]
    if ablation_png:
        shown = ", ".join(f"{a} = “{ABLATION_LABELS[a]}”" for a in ABLATION_LABELS if a in profile.agents)
        out += [f"Variants in this profile: {shown}.", "", f"![ablation curves]({ablation_png})", ""]
    else:
        out += [
            f"Skipped: the profile has none of the ablation variants ({', '.join(ABLATION_VARIANTS)}).",
            "",
        ]
    out += ["### Learned shift", ""]
    if shift_pngs:
        out.append(
            "Per run with a shift.csv: its eval return, then μ (mean) and σ (spread) of the learned "
            "shift in pixels, vs env frames."
        )
        out.append("")
        for run, png in shift_pngs:
            note = shift_drift_note(run)
            out += [
                f"**{run.name}** ({run.state}{_mlflow_link(run)}): {note}",
                "",
                f"![shift {run.name}]({png})",
                "",
            ]
    else:
        out += ["No planned run has shift rows.", ""]
    out += ["### The agents at their final evaluation", ""]
    if strip_pngs:
        out += [
            "Per (agent, task), six frames evenly spaced through the first episode of the last",
            "evaluation of its first seed with a video (the newest `run/videos/step_<frame>.mp4` of the",
            "run folder; every recorded evaluation is in the MLflow run under `videos/`).",
            "",
        ]
        for run, png in strip_pngs:
            out += [
                f"**{run.agent} on {run.task}**: {run.name}{_mlflow_link(run)}",
                "",
                f"![frames {run.name}]({png})",
                "",
            ]
    else:
        out += ["No planned run has a final evaluation video (`video.enabled=false`, or none ran).", ""]
    no_shift = [r.name for r in runs if r.agent in SHIFT_AGENTS and r.state != MISSING and r.shift is None]
    if no_shift:
        out += [f"Learned-shift runs without shift rows: {', '.join(no_shift)}.", ""]
    out += ["## Missing and partial runs", ""]
    bad = [r for r in runs if r.state != COMPLETE]
    if bad:
        out += [
            "Not filled in and not extrapolated: each counts in a Table 2 cell only at the budgets it",
            "actually reached, never in the final column, the curves' mean or at a later budget.",
            "",
        ]
        out += [f"- `{r.name}`: **{r.state}** — {r.note}" for r in bad]
    else:
        out.append("None: every planned run is complete.")
    return "\n".join(out) + "\n"
