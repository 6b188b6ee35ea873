"""A sweep (`shiftnorm-train -m`) goes on past a failing cell and ends with a summary and exit 1."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import mlflow
import pytest

from shiftnorm.runtime.sweep_summary import BadInput, run_cell

from .conftest import seed_mlflow_store
from .test_resume import TINY_CLI

SWEEP_CLI = [
    *[o for o in TINY_CLI if not o.startswith(("task.num_train_frames", "checkpoint.", "eval_every"))],
    "task.num_train_frames=600",
    "eval_every_frames=0",
    "checkpoint.every_frames=0",
]


@pytest.mark.system
def test_a_local_sweep_goes_on_past_a_bad_cell_and_ends_with_a_summary(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"} | {"MUJOCO_GL": "egl"}
    sweep = ["agent.model.lr=-1,0.0001", "hydra.sweep.dir=sweep"]  # cell 0: bad input; cell 1 trains
    seed_mlflow_store(tmp_path)
    proc = subprocess.run(
        [sys.executable, "-m", "shiftnorm.train", "--multirun", *SWEEP_CLI, *sweep],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    out = proc.stdout + proc.stderr
    assert proc.returncode == 1, out
    assert "shiftnorm-train: sweep of 2 cells, 1 failed" in out
    assert (
        "#0 agent.model.lr=-1" in out
        and "BAD_INPUT invalid config: agent.model.lr=-1: allowed a number > 0" in out
    )
    cells = [json.loads(line) for line in (tmp_path / "sweep" / "cells.jsonl").read_text().splitlines()]
    assert sorted((c["job"], c["status"]) for c in cells) == [(0, "BAD_INPUT"), (1, "FINISHED")]
    client = mlflow.MlflowClient(f"sqlite:///{tmp_path}/mlflow.db")
    (run,) = client.search_runs(client.get_experiment_by_name("shiftnorm").experiment_id)
    assert run.info.status == "FINISHED" and run.data.params["agent.model.lr"] == "0.0001"
    # its own name (tests/test_sweep_identity.py) and the overrides as given, as a tag
    assert run.data.tags["mlflow.runName"].startswith("drqv2-cartpole_swingup-s1-")
    assert "agent.model.lr=0.0001" in run.data.tags["overrides"].split()
    assert len({p.name for p in (tmp_path / "sweep").iterdir() if p.is_dir()}) == 2  # a log folder each


class _Outcome:
    def __init__(self, status: str, exit_code: int) -> None:
        self.status, self.exit_code, self.run_id = status, exit_code, "r1"


def test_run_cell_records_each_kind_of_end_and_a_stop_signal_ends_the_sweep() -> None:
    assert run_cell(lambda: _Outcome("FINISHED", 0)) == {"status": "FINISHED", "exit_code": 0, "reason": ""}
    failed = run_cell(lambda: _Outcome("FAILED", 1))
    assert failed["status"] == "FAILED" and failed["exit_code"] == 1 and "MLflow run r1" in failed["reason"]

    def bad():
        raise BadInput("invalid config: x=1: allowed y")

    assert run_cell(bad) == {
        "status": "BAD_INPUT",
        "exit_code": 2,
        "reason": "invalid config: x=1: allowed y",
    }

    def crash():
        raise RuntimeError("disk full")

    assert run_cell(crash) == {"status": "FAILED", "exit_code": 1, "reason": "RuntimeError: disk full"}
    with pytest.raises(SystemExit) as stopped:
        run_cell(lambda: _Outcome("KILLED", 143))
    assert stopped.value.code == 143
