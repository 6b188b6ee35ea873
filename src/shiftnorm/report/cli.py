"""``shiftnorm-report [--params params.yaml] [--runs results] [--out report]``.

Reads the run grid from params.yaml and each run folder ``<runs>/<profile.name>/<agent>-<task>-s<seed>``,
and writes into ``--out``: README.md (the page), table2.md/.csv, iqm.csv, summary.json, curves.csv
and the PNG figures. Bad input: one line on stderr naming the bad path or key, exit code 2.

The run list always comes from ``params.yaml`` (profile.agents x tasks x seeds), never from what lies
in ``results/``: missing and partial runs are reported as such, never filled in or extrapolated.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

from shiftnorm.pipeline.grid import RESULTS_DIR
from shiftnorm.report import ReportError
from shiftnorm.report.exports import run_counts, summary, write_curves_csv, write_summary_json
from shiftnorm.report.figures import (
    ABLATION_LABELS,
    ABLATION_VARIANTS,
    curves_figure,
    frames_figure,
    shift_figure,
)
from shiftnorm.report.iqm import IQMRow, compute_iqm, write_iqm_csv
from shiftnorm.report.page import render_page
from shiftnorm.report.params import Profile, load_profile
from shiftnorm.report.runs import COMPLETE, Run, collect_runs
from shiftnorm.report.stats import BOOTSTRAP_REPS
from shiftnorm.report.table import build_cells, compute_table2
from shiftnorm.report.table_render import write_table2

FIGURES = "figures"  # the PNGs' subfolder of --out
MAX_LISTED = 20  # partial/missing runs printed; the page lists them all


@dataclass(frozen=True)
class Report:
    profile: Profile
    out: Path
    runs: list[Run]
    iqm: list[IQMRow]
    files: list[Path]
    ablation: bool


def build_report(params: Path, runs_root: Path, out: Path, reps: int = BOOTSTRAP_REPS) -> Report:
    """Everything in ``out``; raises ReportError on bad input."""
    profile = load_profile(params)
    runs = collect_runs(profile, runs_root)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ReportError(f"{out}: cannot create the output folder ({exc.strerror})") from None
    cells = build_cells(profile, runs)
    iqm_rows = compute_iqm(profile, cells, reps=reps)
    table = compute_table2(profile, runs, cells)
    files = list(write_table2(out, table))
    write_iqm_csv(out / "iqm.csv", iqm_rows)
    write_curves_csv(out / "curves.csv", runs)
    write_summary_json(out / "summary.json", summary(profile, runs, cells, iqm_rows))
    files += [out / "iqm.csv", out / "curves.csv", out / "summary.json"]
    figures = out / FIGURES  # one folder, so a pipeline can declare it as one output
    figures.mkdir(exist_ok=True)
    files.append(
        curves_figure(
            figures / "learning_curves.png",
            profile.tasks,
            profile.agents,
            runs,
            title=f"profile {profile.name}: eval return vs env frames",
            published_drqv2="drqv2" in profile.agents,
        )
    )
    ablation = any(a in profile.agents for a in ABLATION_VARIANTS)
    ablation_png = figures / "ablation_curves.png"
    if ablation:
        variants = [a for a in ABLATION_LABELS if a in profile.agents]
        title = f"profile {profile.name}: shift-loss ablation (F.5)"
        files.append(curves_figure(ablation_png, profile.tasks, variants, runs, ABLATION_LABELS, title))
    else:
        ablation_png.unlink(missing_ok=True)  # a stale figure of an earlier profile must not be shown
    shift_pngs, strip_pngs = per_run_figures(out, runs)
    files += [out / name for _, name in (*shift_pngs, *strip_pngs)]
    page = render_page(
        profile,
        runs,
        table,
        iqm_rows,
        params,
        runs_root / profile.name,
        f"{FIGURES}/{ablation_png.name}" if ablation else None,
        shift_pngs,
        reps,
        strip_pngs,
    )
    (out / "README.md").write_text(page)
    files.insert(0, out / "README.md")
    return Report(profile, out, runs, iqm_rows, files, ablation)


def per_run_figures(out: Path, runs: list[Run]) -> tuple[list[tuple[Run, str]], list[tuple[Run, str]]]:
    """Each shift run's return + μ/σ figure and each (agent, task)'s frame strip, with their page
    paths; figures of runs no longer planned or recorded are removed."""
    shift_pngs = [(r, f"{FIGURES}/shift_{r.name}.png") for r in runs if r.shift is not None]
    for r, name in shift_pngs:
        shift_figure(out / name, r)
    strip_pngs = [(r, f"{FIGURES}/frames_{r.agent}-{r.task}.png") for r in video_strips(runs)]
    for r, name in strip_pngs:
        frames_figure(out / name, r)
    for pattern, pngs in (("shift_*.png", shift_pngs), ("frames_*.png", strip_pngs)):
        current = {Path(name).name for _, name in pngs}
        for stale in (out / FIGURES).glob(pattern):
            if stale.name not in current:
                stale.unlink()
    return shift_pngs, strip_pngs


def video_strips(runs: list[Run]) -> list[Run]:
    """Per (agent, task), the first seed's run with a final video, complete runs first."""
    chosen: dict[tuple[str, str], Run] = {}
    for r in sorted(runs, key=lambda r: r.state != COMPLETE):  # a stable sort: seeds stay in order
        if r.final_video is not None:
            chosen.setdefault((r.agent, r.task), r)
    order = list(dict.fromkeys((r.agent, r.task) for r in runs))  # the profile's order
    return [chosen[k] for k in order if k in chosen]


def _print_summary(report: Report) -> None:
    c = run_counts(report.runs)
    print(
        f"shiftnorm-report: profile {report.profile.name}: {c['planned']} runs planned, "
        f"{c['complete']} complete, {c['partial']} partial, {c['missing']} missing"
    )
    not_complete = [r for r in report.runs if r.state != COMPLETE]
    for r in not_complete[:MAX_LISTED]:
        print(f"  {r.state}: {r.name} ({r.note})")
    if len(not_complete) > MAX_LISTED:
        print(f"  ... and {len(not_complete) - MAX_LISTED} more (see README.md)")
    for row in report.iqm:
        res = row.result
        print(
            f"  IQM {row.agent} @{row.budget}: {res.iqm:.3f} [{res.ci_low:.3f}, {res.ci_high:.3f}] "
            f"({res.n_scores} of {row.n_planned} runs)"
        )
    if not report.ablation:
        print("  ablation_curves.png skipped: no ablation variant in the profile")
    print(f"wrote {report.out / 'README.md'} and {len(report.files) - 1} more files in {report.out}/")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="shiftnorm-report", description=__doc__.splitlines()[0])
    parser.add_argument("--params", type=Path, default=Path("params.yaml"), help="composed pipeline config")
    parser.add_argument(
        "--runs", type=Path, default=Path(RESULTS_DIR), help="results root (holds <profile>/<run>/)"
    )
    parser.add_argument("--out", type=Path, default=Path("report"), help="output folder")
    parser.add_argument(
        "--reps", type=int, default=BOOTSTRAP_REPS, help="bootstrap replicates for the IQM CIs"
    )
    args = parser.parse_args(argv)
    if args.reps < 1:
        parser.error("--reps must be >= 1")
    try:
        report = build_report(args.params, args.runs, args.out, reps=args.reps)
    except ReportError as exc:
        print(f"shiftnorm-report: error: {exc}", file=sys.stderr)
        sys.exit(2)
    _print_summary(report)


if __name__ == "__main__":
    main()
