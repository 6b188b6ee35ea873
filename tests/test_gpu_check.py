"""scripts/gpu_check.sh's CPU dry run: every phase at toy sizes, and the one JSON it writes.

The JSON's figures are checked against the MLflow store the runs wrote, read here with MLflow's own
client, and against the clock: what a GPU session reads from it must be what the runs did.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import mlflow
import pytest

from shiftnorm.bench.gpu_check import run_progress

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def dry_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict, str]:
    out, work = tmp_path_factory.mktemp("out"), tmp_path_factory.mktemp("work")
    env = dict(os.environ, GPU_CHECK_DRY_RUN="1", OUT=str(out), GPU_CHECK_WORK=str(work))
    env["PYTHON"] = sys.executable
    env["MLFLOW_TRACKING_URI"] = f"sqlite:///{work}/elsewhere.db"  # the script's runs keep their own stores
    proc = subprocess.run(
        ["bash", str(ROOT / "scripts" / "gpu_check.sh")],
        env=env,
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    report = json.loads((out / "gpu-check.json").read_text())
    return out, work, report, proc.stdout


@pytest.mark.system
def test_the_dry_run_writes_checks_bench_and_both_runs(dry_run) -> None:
    out, _, report, _ = dry_run
    assert report["checks"]["cuda_available"] is False and report["checks"]["device"] == "cpu"
    assert 0 < report["checks"]["egl_ms_per_step_and_84px_frame"] < 1000
    rows = report["bench"]["updates"]["rows"]
    assert [(r["agent"], r["mode"], r["status"]) for r in rows] == [("drqv2", "fp32", "ok")]
    assert rows[0]["seconds_per_update"] > 0
    assert set(report["runs"]) == {"drqv2", "shiftnorm"}
    assert report["info"]["dry_run"] == "1"
    assert not (dry_run[1] / "elsewhere.db").exists()
    for name in ("gpu-check.log", "bench.log", "train-drqv2.log", "train-shiftnorm.log"):
        assert (out / name).stat().st_size > 0, name


@pytest.mark.system
def test_each_run_reports_what_its_mlflow_run_logged(dry_run) -> None:
    _, work, report, _ = dry_run
    for agent, run in report["runs"].items():
        client = mlflow.MlflowClient(f"sqlite:///{work}/{agent}/mlflow.db")
        assert run["status"] == "FINISHED" and run["completed"] is True, run
        assert run["frames_reached"] == run["target_frames"] == 400
        history = client.get_metric_history(run["run_id"], "eval/episode_reward")
        # evaluations at frames 0, 200 and 400 (eval_every_frames=200 in the dry run)
        logged = sorted((m.step, m.value) for m in history)
        assert run["eval_curve"] == [[step, round(value, 3)] for step, value in logged]
        assert [frame for frame, _ in run["eval_curve"]] == [0, 200, 400]
        info = client.get_run(run["run_id"]).info
        wall = (info.end_time - info.start_time) / 1000
        assert run["wall_s"] == pytest.approx(wall, abs=0.1)
        # rounded to 2 decimals: rel 1e-3 failed on a slow CPU (fewer than 5 frames/s)
        assert run["frames_per_s"] == pytest.approx(400 / wall, abs=0.0051)
        assert run["collect_frames_per_s_mean"] > 0


def test_a_run_cut_short_is_reported_incomplete(tmp_path: Path) -> None:
    """A run stopped at the deadline: the frames it reached, its curve so far, completed false."""
    client = mlflow.MlflowClient(f"sqlite:///{tmp_path}/mlflow.db")
    run = client.create_run(client.create_experiment("gpu-check"), run_name="drqv2-cartpole_swingup-s1")
    for frame, value in [(0, 20.0), (20000, 150.5)]:
        client.log_metric(run.info.run_id, "eval/episode_reward", value, step=frame)
    client.log_metric(run.info.run_id, "perf/fps", 300.0, step=26000)
    client.set_terminated(run.info.run_id, "KILLED")
    progress = run_progress(tmp_path / "mlflow.db", "drqv2-cartpole_swingup-s1", 100_000)
    assert progress["status"] == "KILLED" and progress["completed"] is False
    assert progress["frames_reached"] == 26000
    assert progress["eval_curve"] == [[0, 20.0], [20000, 150.5]]
    assert progress["collect_frames_per_s_mean"] == 300.0
