"""Exact resume of DrQ-v2 through submitit's preemption sequence, and what a run prints.

The helpers here are shared with test_resume_matrix.py, which stops ShiftNorm and SAC runs with
SIGTERM and SIGKILL (DrQ-v2's update is a subset of ShiftNorm's). No test waits a fixed time. A
stop signal goes once the run has said that its handlers are in place (``wait_until_ready``) and its
first update is logged (``wait_for_updates``: a stop before updates begin ends the run at once,
with nothing worth a checkpoint), polled every 50 ms: the first update is logged at frame ~500, and
the checkpoint the test expects comes at the first episode end, frame 1000, so a tiny run would
have to make 10,000 frames/s (it renders every env step; ~30x the fastest seen) to miss it. A
SIGKILL after a checkpoint freezes the run first (``freeze_then_kill``), so nothing can finish
between the check and the kill.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import mlflow
import pytest

from tests.conftest import CHEAP_PIXELS, SMALL_PIXELS, seed_mlflow_store

pytestmark = pytest.mark.system  # every test runs shiftnorm-train as a process

RUN = "drqv2-cartpole_swingup-s1"
TINY_CLI = [
    "agent.replay.batch_size=8",
    "agent.replay.capacity=5000",
    "agent.model.hidden_dim=32",
    "agent.model.feature_dim=16",
    "agent.model.num_expl_steps=100",
    "agent.loop.num_seed_frames=400",
    "task.num_train_frames=2000",
    "eval_every_frames=2000",
    "num_eval_episodes=1",
    "log_every_frames=100",
    "checkpoint.every_frames=1000",
    "checkpoint.keep_last=2",
    # cheaper pixels and fewer updates (exact resume does not depend on either): a run takes half the
    # time of one at 84 px with an update every 2 steps (24 s against 47 alone on 2 cores)
    "agent.loop.update_every_steps=4",
    *SMALL_PIXELS,
    *CHEAP_PIXELS,
]


def cli(cwd: Path, *overrides: str, flags: tuple[str, ...] = (), seed_store: bool = True) -> subprocess.Popen:
    if seed_store:
        seed_mlflow_store(cwd)
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    env["MUJOCO_GL"] = "egl"
    return subprocess.Popen(
        [sys.executable, "-m", "shiftnorm.train", *flags, *TINY_CLI, *overrides],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def metrics_by_step(store: Path) -> tuple[mlflow.entities.Run, dict[str, dict[int, float]]]:
    client = mlflow.MlflowClient(f"sqlite:///{store}/mlflow.db")
    (run,) = client.search_runs(client.get_experiment_by_name("shiftnorm").experiment_id)
    series = {}
    for key in run.data.metrics:
        if key.startswith("perf/"):
            continue  # wall-clock rates differ between any two runs
        history = sorted(client.get_metric_history(run.info.run_id, key), key=lambda m: m.timestamp)
        series[key] = {m.step: m.value for m in history}  # the last value logged at each step wins
    return run, series


def assert_same_metrics(series: dict[str, dict[int, float]], ref: dict[str, dict[int, float]]) -> None:
    """Every metric logged at the same frames with the same values (float32 round-off allowed)."""
    assert set(series) == set(ref)
    for key in ref:
        assert series[key].keys() == ref[key].keys(), key
        for step, value in ref[key].items():
            assert series[key][step] == pytest.approx(value, rel=1e-6, abs=1e-9), (key, step)


def wait_for(path_glob: str, root: Path, proc: subprocess.Popen, timeout_s: float = 300) -> None:
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        if list(root.glob(path_glob)):
            return
        if proc.poll() is not None:
            raise AssertionError(f"run ended early:\n{proc.stdout.read()}")
        time.sleep(0.05)
    raise AssertionError(f"{path_glob} did not appear")


# What a run logs (to its train.log too) once its stop-signal handlers are in place: a signal sent
# before this line could reach Lightning's handler or the default one instead.
READY = "a checkpoint at the next episode end, then stop"


def wait_until_ready(root: Path, proc: subprocess.Popen, starts: int = 1, timeout_s: float = 300) -> None:
    """Until ``starts`` runs launched under ``root`` (this one and those before it) have said READY."""
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        said = sum(p.read_text().count(READY) for p in root.rglob("train.log"))
        if said >= starts:
            return
        if proc.poll() is not None:
            raise AssertionError(f"run ended before it was ready:\n{proc.stdout.read()}")
        time.sleep(0.05)
    raise AssertionError(f"no run under {root} said it handles stop signals")


def wait_for_updates(
    root: Path, proc: subprocess.Popen, after_frame: int = 0, timeout_s: float = 300
) -> None:
    """Until the run under ``root`` has logged train/critic_loss past ``after_frame`` (updates began)."""
    client = mlflow.MlflowClient(f"sqlite:///{root}/mlflow.db")
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        experiment = client.get_experiment_by_name("shiftnorm")
        runs = client.search_runs(experiment.experiment_id) if experiment else []
        history = client.get_metric_history(runs[0].info.run_id, "train/critic_loss") if runs else []
        if any(m.step > after_frame for m in history):
            return
        if proc.poll() is not None:
            raise AssertionError(f"run ended early:\n{proc.stdout.read()}")
        time.sleep(0.05)
    raise AssertionError(f"no update logged past frame {after_frame} under {root}")


def freeze_then_kill(proc: subprocess.Popen) -> None:
    """SIGKILL, after SIGSTOP: the run can do nothing more (finish, write) between the check that
    made the caller kill it and the kill."""
    proc.send_signal(signal.SIGSTOP)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    root = tmp_path_factory.mktemp("straight")
    proc = cli(root, seed_store=False)  # the run makes its store: its output must not say so
    out, _ = proc.communicate(timeout=900)
    assert proc.returncode == 0, out
    UNINTERRUPTED_OUTPUT.append(out)
    return metrics_by_step(root)


UNINTERRUPTED_OUTPUT: list[str] = []  # what the uninterrupted run printed (stdout and stderr)


def test_a_run_prints_one_bar_no_library_chatter_and_one_summary_line(uninterrupted):
    (out,) = UNINTERRUPTED_OUTPUT
    for chatter in (
        "Training:",
        "Epoch 0",
        "GPU available",
        "TPU available",
        "Tip:",
        "LeafSpec",
        "max_epochs",
        "weights_only",
        "Creating initial MLflow database",
        "Using bfloat16",
    ):
        assert chatter not in out, chatter
    assert re.search(r"DrQV2 \[(seed|train)\]", out)  # the one bar, named by the agent, with its phase
    assert re.search(
        r"DrQV2 on cartpole_swingup, seed 1: 2000 frames \(1000 env steps at action repeat 2", out
    )
    (summary,) = [line for line in out.splitlines() if "FINISHED at 2000/2000 frames after" in line]
    assert re.search(
        r"\(\d+\.\d frames/s\); last eval return \d+\.\d, last train return \d+\.\d; MLflow run", summary
    )


def _submitit_task_pid(root: Path, launcher: subprocess.Popen, timeout_s: float = 300) -> int:
    """The pid of the job's task process, which submitit's local executor starts (and restarts)."""
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        found = subprocess.run(
            ["pgrep", "-f", f"submitit.core._submit {root}"], capture_output=True, text=True, check=False
        ).stdout.split()
        if found:
            return int(found[0])
        if launcher.poll() is not None:
            raise AssertionError(f"launcher ended early:\n{launcher.stdout.read()}")
        time.sleep(0.2)
    raise AssertionError("no submitit task process appeared")


def test_submitit_preemption_checkpoints_requeues_and_continues_the_same_run(uninterrupted, tmp_path):
    """The launcher's preemption sequence, for real: hydra-submitit-launcher's local executor runs the
    job under submitit's own signal handlers; USR2 reaches the task (what ``--signal=USR2@300`` sends
    on Slurm); submitit requeues (the local executor restarts the task) and the job continues."""
    proc = cli(
        tmp_path,
        "checkpoint.every_frames=0",  # the only checkpoint is the preemption's
        "hydra/launcher=submitit_local",
        "hydra.launcher.timeout_min=60",
        f"hydra.launcher.submitit_folder={tmp_path}/submitit",
        "hydra.sweep.dir=multirun",
        flags=("--multirun",),
    )
    pid = _submitit_task_pid(tmp_path / "submitit", proc)
    wait_until_ready(tmp_path, proc)
    wait_for_updates(tmp_path, proc)  # learned state to carry over; the checkpoint comes at frame 1000
    os.kill(pid, signal.SIGUSR2)
    out, _ = proc.communicate(timeout=900)
    assert proc.returncode == 0, out

    logs = "\n".join(p.read_text() for p in (tmp_path / "submitit").rglob("*.out"))
    assert "received SIGUSR2: checkpointing at the next episode end" in logs
    assert "Requeued job" in logs and "frame-000000001000.ckpt (frame 1000)" in logs  # resumed there
    run, series = metrics_by_step(tmp_path)  # one MLflow run, continued by the requeued job
    ref_run, ref = uninterrupted
    assert run.info.status == "FINISHED"
    assert_same_metrics(series, ref)
    # a sweep cell's name carries a hash of its other overrides (tests/test_sweep_identity.py)
    (cell_dir,) = (tmp_path / "checkpoints").glob(f"{RUN}-*")
    (run_dir,) = cell_dir.iterdir()
    assert (run_dir / "STATUS").read_text().startswith("FINISHED")
