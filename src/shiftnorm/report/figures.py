"""PNG figures: learning curves (Figure 2 style), the F.5 ablation (Figure 3 style), learned shifts.

Figures are built with matplotlib's object API on the Agg canvas (no pyplot, no display, no global
backend state), so the report runs headless and inside tests.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from shiftnorm.aug.shift_units import pixels_per_unit
from shiftnorm.report.published import drqv2_curves
from shiftnorm.report.runs import COMPLETE, PARTIAL, SHIFT_COLUMNS, Run
from shiftnorm.report.stats import STD_DDOF

# F.5's names of the four shift-loss variants, in the paper's order.
ABLATION_LABELS = {
    "shiftnorm_critic": "with critic",
    "shiftnorm_xstats": "with xstats & critic",
    "shiftnorm_hdist": "with h-dist & critic",
    "shiftnorm": "with all",
}
ABLATION_VARIANTS = ("shiftnorm_critic", "shiftnorm_xstats", "shiftnorm_hdist")  # without "with all"


def mean_curve(runs: Sequence[Run]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frames, mean and population std over the runs that have an evaluation at each frame."""
    frames = np.unique(np.concatenate([r.eval_frames for r in runs])) if runs else np.zeros(0, dtype=np.int64)
    means, stds = [], []
    for f in frames:
        vals = np.array([r.eval_returns[r.eval_frames == f][0] for r in runs if (r.eval_frames == f).any()])
        means.append(vals.mean())
        stds.append(vals.std(ddof=STD_DDOF))
    return frames, np.asarray(means), np.asarray(stds)


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, format="png", dpi=110)
    return path


def curves_figure(
    path: Path,
    tasks: Sequence[str],
    agents: Sequence[str],
    runs: Sequence[Run],
    labels: Mapping[str, str] | None = None,
    title: str = "",
    published_drqv2: bool = False,
) -> Path:
    """One subplot per task: per agent, mean ± std shading over its complete runs vs env frames;
    partial runs as thin dashed lines of their own (not in the mean)."""
    labels = labels or {}
    ncols = min(3, len(tasks))
    nrows = math.ceil(len(tasks) / ncols)
    fig = Figure(figsize=(4.6 * ncols, 3.4 * nrows + 0.6), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    colors = [f"C{i % 10}" for i in range(len(agents))]
    for ax, task in zip(axes, tasks, strict=False):
        xmax = 0
        for agent, color in zip(agents, colors, strict=True):
            group = [r for r in runs if r.agent == agent and r.task == task and len(r.eval_frames)]
            complete = [r for r in group if r.state == COMPLETE]
            label = labels.get(agent, agent)
            if complete:
                x, m, s = mean_curve(complete)
                ax.plot(x, m, color=color, label=f"{label} (n={len(complete)})")
                ax.fill_between(x, m - s, m + s, color=color, alpha=0.2, linewidth=0)
                xmax = max(xmax, int(x.max()))
            for i, r in enumerate(r for r in group if r.state == PARTIAL):
                ax.plot(
                    r.eval_frames,
                    r.eval_returns,
                    color=color,
                    linestyle="--",
                    linewidth=0.8,
                    label=f"{label} partial run(s)" if i == 0 else None,
                )
                xmax = max(xmax, int(r.eval_frames.max()))
        if published_drqv2 and task in drqv2_curves():
            points = [p for f, p in sorted(drqv2_curves()[task].items()) if f <= xmax]
            if points:
                ax.errorbar(
                    [p.frames for p in points],
                    [p.mean for p in points],
                    yerr=[p.std for p in points],
                    fmt="kx",
                    capsize=3,
                    label="DrQ-v2 published",
                )
        ax.set_title(task)
        ax.set_xlabel("env frames")
        ax.set_ylabel("episode return")
        if ax.has_data():
            ax.legend(fontsize="small")
        else:
            ax.text(0.5, 0.5, "no runs with evaluations", ha="center", va="center", transform=ax.transAxes)
    for ax in axes[len(tasks) :]:
        ax.set_visible(False)
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def shift_drift_note(run: Run) -> str:
    """What the shift's optimizer allows it to move over the run, next to how far it moved.

    Adam moves each of mu_x, mu_y, sigma_x, sigma_y by at most about lr units per update: lr pixels
    in ``pixels``, lr * (size + 2 pad) / 2 pixels in ``normalized`` (46 lr px at 84 + 2*4); a plain
    gradient step (sgd) has no such bound. Updates are counted from the seed frames on, one per
    update_every_steps. Runs that recorded no unit were optimized in pixels.
    """
    if run.shift is None:
        return ""
    frames = run.shift["frame"]
    moved = max(float(np.ptp(run.shift[name])) for name in SHIFT_COLUMNS[1:])
    observed = f"largest observed range of μ, σ: {moved:.2g} px"
    opt = run.shift_optimizer
    if opt is None or run.action_repeat is None:
        return f"{observed} (optimizer settings not recorded)"
    frames_per_update = opt["update_every_steps"] * run.action_repeat
    updates = max(0, int(frames[-1]) - opt["num_seed_frames"]) // frames_per_update
    units = opt.get("shift_units", "pixels")
    px_per_unit = 1.0 if units == "pixels" else pixels_per_unit(units, opt["image_size"], opt["shift_pad"])
    in_units = "" if units == "pixels" else f" in {units} units ({px_per_unit:g} px each)"
    if opt["aug_optimizer"] == "adam":
        bound = opt["aug_lr"] * px_per_unit * updates
        allowed = (
            f"Adam at lr {opt['aug_lr']:g}{in_units}: at most ≈{bound:.2g} px per component over "
            f"{updates:,} updates"
        )
    else:
        allowed = (
            f"SGD at lr {opt['aug_lr']:g}{in_units}: lr × gradient per update, no a-priori bound "
            f"({updates:,} updates)"
        )
    return f"{allowed}; {observed}"


def shift_figure(path: Path, run: Run) -> Path:
    """The run's eval return, then its learned shift's mean (mu_x, mu_y) and spread (sigma_x,
    sigma_y) in pixels, all vs env frames, side by side.

    Each shift axis spans at least 1 px, so a drift of 1e-5 px is drawn flat, not autoscaled into a trend.
    """
    if run.shift is None:
        raise ValueError(f"{run.name} has no shift rows")
    fig = Figure(figsize=(13, 3.8), layout="constrained")
    ax_return, ax_mu, ax_sigma = fig.subplots(1, 3)
    ax_return.plot(run.eval_frames, run.eval_returns, marker="o", markersize=3)
    ax_return.set_xlabel("env frames")
    ax_return.set_ylabel("eval return (mean of the episodes)")
    frames = run.shift["frame"]
    for ax, names, what in (
        (ax_mu, ("mu_x", "mu_y"), "mean μ"),
        (ax_sigma, ("sigma_x", "sigma_y"), "spread σ"),
    ):
        for name in names:
            ax.plot(frames, run.shift[name], label=name)
        values = np.concatenate([run.shift[name] for name in names])
        low, high = float(values.min()), float(values.max())
        if high - low < 1.0:
            middle = (low + high) / 2
            ax.set_ylim(middle - 0.5, middle + 0.5)
        ax.set_xlabel("env frames")
        ax.set_ylabel(f"shift {what} (pixels)")
        ax.legend(fontsize="small")
    suffix = "" if run.state == COMPLETE else f" ({run.state}: {run.note})"
    fig.suptitle(f"{run.name}{suffix}: return and learned shift\n{shift_drift_note(run)}", fontsize="medium")
    return _save(fig, path)


def frames_figure(path: Path, run: Run, count: int = 6) -> Path:
    """``count`` frames evenly spaced through the run's final evaluation video, in one row."""
    from shiftnorm.runtime.videos import decode_frames, frame_strip

    if run.final_video is None:
        raise ValueError(f"{run.name} has no final video")
    frames = decode_frames(run.final_video)
    strip = frame_strip(frames, count)
    height, width = strip.shape[:2]
    fig = Figure(figsize=(width / 60, height / 60 + 0.5), layout="constrained")
    ax = fig.subplots()
    ax.imshow(strip, interpolation="nearest")
    ax.set_axis_off()
    at = f" at {run.final_video_frame:,} frames" if run.final_video_frame is not None else ""
    ax.set_title(f"{run.name}: final evaluation episode{at}, {len(frames)} frames", fontsize="small")
    return _save(fig, path)
