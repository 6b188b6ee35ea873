"""One record per planned run (profile.agents x tasks x seeds): its state, eval curve and shift.

A run is *complete* when metrics.json says FINISHED and it reached its ``num_train_frames``;
*partial* when it exists but stopped early (FAILED, KILLED, or fewer frames); *missing* when its
folder or metrics.json is absent. Malformed files are errors (ReportError), not missing runs:
silently dropping a run with a broken file would bias the table.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from shiftnorm.pipeline.grid import Profile, run_folder, run_name
from shiftnorm.report import ReportError
from shiftnorm.runtime.videos import VIDEO_DIR, newest_video

COMPLETE, PARTIAL, MISSING = "complete", "partial", "missing"
STATUSES = ("FINISHED", "FAILED", "KILLED")
EVAL_COLUMNS = ("frame", "env_step", "episode_reward")
SHIFT_COLUMNS = ("frame", "mu_x", "mu_y", "sigma_x", "sigma_y")
SHIFT_AGENTS = frozenset({"shiftnorm", "shiftnorm_critic", "shiftnorm_xstats", "shiftnorm_hdist"})


def _empty() -> np.ndarray:
    return np.zeros(0)


@dataclass(frozen=True, eq=False)  # holds numpy arrays: compare runs by name
class Run:
    agent: str
    task: str
    seed: int
    path: Path
    state: str  # COMPLETE, PARTIAL or MISSING
    note: str = ""  # why partial or missing, for the page
    status: str | None = None
    frames: int | None = None
    num_train_frames: int | None = None
    action_repeat: int | None = None
    run_id: str | None = None
    experiment_id: str | None = None  # with run_id: the run's page in the MLflow UI
    final_video: Path | None = None  # the newest run/videos/step_<frame>.mp4, if any was recorded
    final_video_frame: int | None = None
    eval_frames: np.ndarray = field(default_factory=_empty)  # int64, ascending
    eval_returns: np.ndarray = field(default_factory=_empty)
    shift: dict[str, np.ndarray] | None = None  # SHIFT_COLUMNS -> values; None without shift rows
    # aug_optimizer, aug_lr, num_seed_frames, update_every_steps of a learned shift (metrics.json)
    shift_optimizer: dict[str, Any] | None = None
    environment: dict[str, Any] | None = None  # metrics.json: what produced the run (env.* tags)

    @property
    def name(self) -> str:
        return run_name(self.agent, self.task, self.seed)

    @property
    def eval_interval(self) -> int | None:
        """Frames between evaluations, from the run's own eval frames (median gap); None if < 2 evals."""
        if len(self.eval_frames) < 2:
            return None
        return int(np.median(np.diff(self.eval_frames)))

    @property
    def last_eval(self) -> tuple[int, float] | None:
        if len(self.eval_frames) == 0:
            return None
        return int(self.eval_frames[-1]), float(self.eval_returns[-1])


def read_csv(path: Path, columns: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Float columns of a CSV file whose header has ``columns``; ReportError naming the bad line."""
    try:
        with path.open(newline="") as f:
            reader = csv.DictReader(f)
            header = reader.fieldnames or []
            absent = [c for c in columns if c not in header]
            if absent:
                raise ReportError(f"{path}: header {','.join(header)!r} lacks column(s) {', '.join(absent)}")
            values: dict[str, list[float]] = {c: [] for c in columns}
            for row in reader:
                for c in columns:
                    try:
                        v = float(row[c])
                    except (TypeError, ValueError):
                        raise ReportError(
                            f"{path}:{reader.line_num}: {c}={row[c]!r} is not a number"
                        ) from None
                    if not math.isfinite(v):
                        raise ReportError(f"{path}:{reader.line_num}: {c}={row[c]!r} is not finite")
                    values[c].append(v)
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ReportError(f"{path}: cannot read ({exc})") from None
    return {c: np.asarray(v, dtype=float) for c, v in values.items()}


def _by_frame(frames: np.ndarray, *series: np.ndarray) -> tuple[np.ndarray, ...]:
    """Sorted by frame; a frame written twice (a resumed run re-logging after its checkpoint) keeps
    the later row, as the producer does for MLflow metrics."""
    order = np.argsort(frames, kind="stable")
    frames = frames[order].astype(np.int64)
    keep = np.append(frames[1:] != frames[:-1], True)  # the last row of each frame
    return (frames[keep], *(s[order][keep] for s in series))


def _read_metrics(path: Path, agent: str, task: str, seed: int) -> dict[str, Any]:
    try:
        metrics = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ReportError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(metrics, dict):
        raise ReportError(f"{path}: expected a JSON object")
    for key, kind in (("status", str), ("frames", int), ("num_train_frames", int), ("action_repeat", int)):
        if key not in metrics:
            raise ReportError(f"{path}: missing key {key}")
        if not isinstance(metrics[key], kind) or isinstance(metrics[key], bool):
            raise ReportError(f"{path}: {key} must be {kind.__name__}, got {metrics[key]!r}")
    if metrics["action_repeat"] <= 0 or metrics["frames"] < 0 or metrics["num_train_frames"] <= 0:
        raise ReportError(f"{path}: frames, num_train_frames and action_repeat must be positive")
    for key, expected in (("agent", agent), ("task", task), ("seed", seed)):
        if key in metrics and metrics[key] != expected:
            raise ReportError(f"{path}: {key} is {metrics[key]!r} but the folder is for {expected!r}")
    return metrics


def load_run(folder: Path, agent: str, task: str, seed: int) -> Run:
    """The run in ``folder`` (which may not exist)."""
    base = {"agent": agent, "task": task, "seed": seed, "path": folder}
    if not folder.is_dir():
        return Run(**base, state=MISSING, note="no run folder")
    metrics_path = folder / "metrics.json"
    if not metrics_path.is_file():
        return Run(**base, state=MISSING, note="no metrics.json")
    m = _read_metrics(metrics_path, agent, task, seed)
    eval_path = folder / "eval.csv"
    frames, returns = _empty(), _empty()
    if eval_path.is_file():
        cols = read_csv(eval_path, EVAL_COLUMNS)
        frames, returns = _by_frame(cols["frame"], cols["episode_reward"])
    shift = None
    shift_path = folder / "shift.csv"
    if shift_path.is_file():
        cols = read_csv(shift_path, SHIFT_COLUMNS)
        if len(cols["frame"]):  # agents without a learned shift write the header only
            sorted_cols = _by_frame(cols["frame"], *(cols[c] for c in SHIFT_COLUMNS[1:]))
            shift = dict(zip(SHIFT_COLUMNS, sorted_cols, strict=True))
    video = newest_video(folder / "run" / VIDEO_DIR)
    status, reached, target = m["status"], m["frames"], m["num_train_frames"]
    if status == "FINISHED" and reached >= target:
        state, note = COMPLETE, ""
    else:
        state = PARTIAL
        why = status if status in STATUSES else f"status {status!r}"
        note = f"{why}, reached {reached:,} of {target:,} frames"
    if len(frames) == 0:
        note = f"{note}; no evaluations" if note else "no evaluations"
    return Run(
        **base,
        state=state,
        note=note,
        status=status,
        frames=reached,
        num_train_frames=target,
        action_repeat=m["action_repeat"],
        run_id=m.get("run_id") if isinstance(m.get("run_id"), str) else None,
        experiment_id=m.get("experiment_id") if isinstance(m.get("experiment_id"), str) else None,
        final_video=video[1] if video else None,
        final_video_frame=video[0] if video else None,
        eval_frames=frames,
        eval_returns=returns,
        shift=shift,
        shift_optimizer=m.get("shift_optimizer") if isinstance(m.get("shift_optimizer"), dict) else None,
        environment=m.get("environment") if isinstance(m.get("environment"), dict) else None,
    )


def collect_runs(profile: Profile, runs_root: Path) -> list[Run]:
    """Every planned run of ``profile``, in agents x tasks x seeds order; never globs ``runs_root``
    (stale folders of an older, bigger grid may lie there)."""
    if not runs_root.is_dir():
        raise ReportError(f"{runs_root}: runs root is not a directory")
    return [
        load_run(run_folder(runs_root, profile.name, a, t, s), a, t, s)
        for a in profile.agents
        for t in profile.tasks
        for s in profile.seeds
    ]
