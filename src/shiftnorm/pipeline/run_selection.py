"""Which MLflow run holds a grid cell's training, when several share its agent, task and seed tags.

An evaluation (``shiftnorm-eval``) logs its own run with the cell's three tags; a relaunch with
``resume=never`` starts a second training run of the same cell. The export must read the training,
and the finished one: evaluation runs are skipped (``run_kind=eval``, or, from before that tag, an
``evaluated_run_id``), then the newest FINISHED training run is taken, else the newest of any status.
"""

from __future__ import annotations

from typing import Any

RUN_KIND_TAG = "run_kind"  # "train" (shiftnorm-train) or "eval" (shiftnorm-eval)
TRAINING_PARAM = "task.num_train_frames"  # logged by every training run, by no evaluation


def why_not_training(run: Any) -> str | None:
    """None for a training run; otherwise why the run is not one."""
    tags = run.data.tags
    if tags.get(RUN_KIND_TAG) == "eval" or "evaluated_run_id" in tags:
        return f"an evaluation run (of {tags.get('evaluated_run_id', '?')})"
    if TRAINING_PARAM not in run.data.params:
        return f"not a training run (no {TRAINING_PARAM} param)"
    return None


def training_run_of_cell(
    client: Any, experiment_id: str, agent: str, task: str, seed: int
) -> tuple[Any | None, list[str]]:
    """(the cell's training run or None, one line per run passed over, saying why)."""
    query = f"tags.agent = '{agent}' and tags.task = '{task}' and tags.seed = '{seed}'"
    runs = client.search_runs(
        [experiment_id], query, order_by=["attributes.start_time DESC"], max_results=1000
    )
    skipped, training = [], []
    for run in runs:
        reason = why_not_training(run)
        if reason is None:
            training.append(run)
        else:
            skipped.append(f"run {run.info.run_id}: {reason}")
    finished = [r for r in training if r.info.status == "FINISHED"]
    chosen = (finished or training or [None])[0]  # newest first
    for run in training:
        if run is not chosen:
            why = "a newer FINISHED run exists" if run.info.status == "FINISHED" else "not FINISHED"
            skipped.append(f"run {run.info.run_id}: training, {run.info.status}, {why}")
    if chosen is not None and chosen.info.status != "FINISHED":
        skipped.append(
            f"no FINISHED training run: took the newest, {chosen.info.run_id} ({chosen.info.status})"
        )
    return chosen, skipped
