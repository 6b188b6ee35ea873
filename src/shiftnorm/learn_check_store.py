"""The learning check's store and curves: each run as its MLflow store holds it (the newest of its
name across the check's work folders) and its evaluation curve as a CSV (``shiftnorm.learn_check``)."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import NamedTuple

from shiftnorm.learn_check_judge import RunResult
from shiftnorm.runtime.tracking import newest_run

EXPERIMENT = "learn-check"  # the MLflow experiment of the check's runs, in <work>/mlflow.db
EVAL_METRIC = "eval/episode_reward"
PRECISION_ALIASES = {"32": "32-true"}  # the config accepts both spellings of fp32 (config/keys.py)


class StoredRun(NamedTuple):
    """One run as the check's store holds it (read_newest_run)."""

    run_id: str
    status: str
    curve: list[tuple[int, float]]  # (env frame, mean evaluation return)
    precision: str  # trainer.precision as it ran (perf.cpu_mode=auto logs the mode it took)
    threads: str  # env.torch_threads ("" before runs recorded it, 2026-12-22)
    wall_s: float  # MLflow's end minus start (0 while it runs)

    def as_result(
        self, name: str, seed: int, control_of: str | None, exit_code: int = 0, wall_s: float | None = None
    ) -> RunResult:
        """This run judged as ``name`` on ``seed``; ``wall_s``: the command's own when it trained it now."""
        wall = self.wall_s if wall_s is None else wall_s
        run = (self.run_id, self.status, exit_code, wall, self.curve)
        return RunResult(name, seed, *run, control_of, self.precision, self.threads)


def read_newest_run(works: list[Path], run_name: str) -> StoredRun:
    """The newest MLflow run of this name across the stores of these work folders (one: the check's)."""
    import mlflow

    newest = None
    for work in works:
        uri = f"sqlite:///{work.resolve()}/mlflow.db"
        run = newest_run(uri, run_name, EXPERIMENT)
        if run is not None and (newest is None or run.info.start_time > newest[1].info.start_time):
            newest = (uri, run)
    if newest is None:
        return StoredRun("", "NOT_STARTED", [], "", "", 0.0)
    uri, run = newest
    history = mlflow.MlflowClient(uri).get_metric_history(run.info.run_id, EVAL_METRIC)
    curve = sorted((int(m.step), float(m.value)) for m in history)
    precision = run.data.params.get("trainer.precision", "")
    wall = (run.info.end_time - run.info.start_time) / 1000 if run.info.end_time else 0.0
    return StoredRun(
        run.info.run_id,
        run.info.status,
        curve,
        PRECISION_ALIASES.get(precision, precision),
        run.data.tags.get("env.torch_threads", ""),
        wall,
    )


def write_curve(result: RunResult, folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{result.agent}-s{result.seed}.csv"
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["frame", "eval_return"])
        writer.writerows((frame, f"{value:.3f}") for frame, value in result.curve)
    return path


def read_curve(path: Path) -> list[tuple[int, float]]:
    """(env frame, eval return) of a curve CSV: write_curve's ``frame,eval_return``, or the calibration
    files of docs/learning-check/ written before it (``frame,kind,return``; their eval rows)."""
    with path.open() as f:
        rows = list(csv.DictReader(f))
    if rows and "kind" in rows[0]:
        return [(int(r["frame"]), float(r["return"])) for r in rows if r["kind"] == "eval"]
    return [(int(r["frame"]), float(r["eval_return"])) for r in rows]
