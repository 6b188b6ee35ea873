"""Exact resume for ShiftNorm and SAC, from both kinds of stop, in one continued run per agent.

The run is stopped twice: by SIGTERM (a graceful stop: checkpoint at the next episode end, KILLED)
and later by SIGKILL (nothing recorded: the last periodic checkpoint is all there is, and the work
after it is redone). ``checkpoint.keep_last=1`` prunes the older checkpoints, and the middle segment
runs with another ``perf.replay_frames`` (the same samples from a torch tensor instead of numpy).
Every logged value must equal an uninterrupted run's: for ShiftNorm that needs mu, sigma and their
optimizer, the momentum networks, the BatchNorm buffers and Eq. 9's running reference restored; for
SAC log alpha and its optimizer. (DrQ-v2's own case, through submitit's preemption, is in test_resume.py.)

Neither stop races the run (test_resume.py's helpers say why): SIGTERM goes once the run handles
stop signals and has logged its first update (frame ~300; its checkpoint comes at the first episode
end, frame 1000), and SIGKILL once the frame-2000 checkpoint exists, the run frozen first (SIGSTOP).
"""

from __future__ import annotations

import re
import signal
import subprocess
import time
from pathlib import Path

import mlflow
import pytest

from tests.test_resume import (
    TINY_CLI,
    assert_same_metrics,
    cli,
    freeze_then_kill,
    metrics_by_step,
    wait_for_updates,
    wait_until_ready,
)

pytestmark = pytest.mark.system  # every test runs shiftnorm-train as a process

MATRIX_CLI = [
    *[
        o
        for o in TINY_CLI
        if not o.startswith(("task.num_train_frames", "checkpoint.", "eval_every", "agent.loop"))
    ],
    "task.num_train_frames=3000",
    "eval_every_frames=3000",
    "checkpoint.every_frames=1000",
    "checkpoint.keep_last=1",
    # few renders (an episode is still 1000 frames, 200 steps) and 140 updates in the 3000 frames
    # (50 in each later segment), the state each segment must carry. A block of update_every_steps
    # steps must end on the episode end at frame 1000 (20 frames here), or the SIGTERM checkpoint
    # cannot come there. The first update comes at frame 220, so the SIGTERM that follows the first
    # logged one (frame 300) has 700 frames (140 steps, 35 updates) to land before that episode end.
    "task.action_repeat=5",
    "agent.loop.num_seed_frames=200",
    "agent.loop.update_every_steps=4",
]


def _run(cwd: Path, agent: str, *overrides: str):
    return cli(cwd, f"agent={agent}", *MATRIX_CLI, *overrides)


def _uninterrupted(root: Path, agent: str):
    root.mkdir()
    proc = _run(root, agent)
    out, _ = proc.communicate(timeout=900)
    assert proc.returncode == 0, out
    return metrics_by_step(root)


def wait_until_pruned(new: Path, old: Path, proc: subprocess.Popen, timeout_s: float = 300) -> None:
    """Until ``new`` exists and ``old`` is gone (checkpoint.keep_last=1 pruned it)."""
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        if new.exists() and not old.exists():
            return
        if proc.poll() is not None:
            raise AssertionError(f"run ended early:\n{proc.stdout.read()}")
        time.sleep(0.05)
    raise AssertionError(f"{new.name} did not appear with {old.name} pruned")


@pytest.mark.parametrize("agent", ["shiftnorm", "sac"])
def test_sigterm_then_sigkill_with_pruning_and_a_perf_change_resumes_exactly(agent, tmp_path):
    ref_run, ref = _uninterrupted(tmp_path / "straight", agent)

    chain = tmp_path / "chain"
    chain.mkdir()
    run_name = f"{agent}-cartpole_swingup-s1"
    first = _run(chain, agent)
    wait_until_ready(chain, first)
    wait_for_updates(chain, first)
    first.send_signal(signal.SIGTERM)
    out, _ = first.communicate(timeout=300)
    assert first.returncode == 128 + signal.SIGTERM, out
    assert re.search(r"KILLED at 1000/3000 frames after", out)  # the summary line of a stopped run
    (ckpt_dir,) = (chain / "checkpoints" / run_name).iterdir()
    assert (ckpt_dir / "STATUS").read_text().startswith("KILLED")
    assert [p.name for p in ckpt_dir.glob("frame-*.ckpt")] == ["frame-000000001000.ckpt"]  # at an episode end
    client = mlflow.MlflowClient(f"sqlite:///{chain}/mlflow.db")
    (stopped,) = client.search_runs(client.get_experiment_by_name("shiftnorm").experiment_id)
    assert stopped.info.status == "KILLED"

    second = _run(chain, agent, "perf.replay_frames=pinned")
    # killed only once the save has finished, prune included: the new checkpoint appears (os.replace)
    # before the old one is pruned, and a kill in between is a kill mid-save, not this test's case
    wait_until_pruned(ckpt_dir / "frame-000000002000.ckpt", ckpt_dir / "frame-000000001000.ckpt", second)
    freeze_then_kill(second)
    assert sorted(p.name for p in ckpt_dir.glob("frame-*.ckpt")) == ["frame-000000002000.ckpt"]  # pruned
    assert not (ckpt_dir / "STATUS").exists()  # a SIGKILLed run records nothing

    third = _run(chain, agent)
    out, _ = third.communicate(timeout=900)
    assert third.returncode == 0, out
    assert "resuming MLflow run" in out

    run, series = metrics_by_step(chain)  # exactly one MLflow run, continued twice
    assert run.info.status == ref_run.info.status == "FINISHED"
    assert_same_metrics(series, ref)
    if agent == "shiftnorm":
        assert {"aug/mu_x", "aug/sigma_x", "train/loss_batchstats_eq9"} <= set(ref)
    else:
        assert "train/alpha" in ref
    assert (ckpt_dir / "STATUS").read_text().startswith("FINISHED")
