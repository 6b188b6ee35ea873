"""A non-finite loss fails the run and keeps the last good checkpoint; a torn write is ignored."""

from __future__ import annotations

import mlflow
import numpy as np
import pytest
import torch

from shiftnorm.agents.drqv2 import DrQV2
from shiftnorm.replay.archive import ReplayArchive
from shiftnorm.runtime.checkpoints import StreamLoader, checkpoints_in, read_status, resolve_resume
from shiftnorm.train import build, train

from .conftest import TINY, compose_config, seed_mlflow_store

pytestmark = pytest.mark.system  # a real tiny training run

OVERRIDES = [*TINY, "task.num_train_frames=2000", "eval_every_frames=0", "checkpoint.every_frames=1000"]


def test_nan_loss_marks_run_failed_and_keeps_last_checkpoint(in_tmp, monkeypatch):
    real_loss = DrQV2.critic_loss

    def poisoned(self, *args, **kwargs):
        loss, info = real_loss(self, *args, **kwargs)
        return (loss * float("nan"), info) if self.frames >= 1200 else (loss, info)

    monkeypatch.setattr(DrQV2, "critic_loss", poisoned)
    cfg = compose_config(OVERRIDES)
    seed_mlflow_store(in_tmp)
    outcome = train(cfg, in_tmp / "runs" / "nan", in_tmp)
    assert outcome.status == "FAILED" and outcome.exit_code == 1
    run = mlflow.MlflowClient(f"sqlite:///{in_tmp}/mlflow.db").get_run(outcome.run_id)
    assert run.info.status == "FAILED"
    assert run.data.tags["failed_at_frame"] == "1200"
    assert run.data.tags["non_finite"].startswith("train/critic_loss=nan")
    run_dir = in_tmp / "checkpoints" / "drqv2-cartpole_swingup-s1" / outcome.run_id
    assert read_status(run_dir) == "FAILED"
    assert [f for f, _ in checkpoints_in(run_dir)] == [1000]  # the last good one, nothing after
    ckpt = torch.load(checkpoints_in(run_dir)[0][1], map_location="cpu", weights_only=False)
    assert all(torch.isfinite(t).all() for t in ckpt["state_dict"].values() if t.is_floating_point())

    # A crash in the middle of the next checkpoint leaves a .tmp file and a replay segment past the
    # last complete checkpoint: both are ignored, and the complete checkpoint restores the stream.
    (run_dir / "frame-000000002000.ckpt.tmp").write_bytes(b"torn")
    archive = ReplayArchive(run_dir / "replay")
    (end,) = [e for _, e, _ in archive.segments()]
    np.savez(run_dir / "replay" / f"seg_{end:012d}_{end + 7:012d}.npz", frames=np.zeros(1))
    assert resolve_resume(str(run_dir), in_tmp) == run_dir / "frame-000000001000.ckpt"
    state = next(s for s in ckpt["loops"]["fit_loop"]["state_dict"]["combined_loader"] if s.get("resumable"))
    _, stream = build(cfg, archive=archive)
    StreamLoader(stream).load_state_dict(state)
    assert stream.frames == 1000 and stream.storage.num_added == state["replay_num_added"] == end
    assert [e for _, e, _ in archive.segments()] == [end]  # the torn segment is dropped
    batch = next(iter(stream))
    assert batch.frames == 1004
