"""A batch too large for the memory there is gets one line and exit 2 before anything is written.

Before, ``agent.replay.batch_size=1000000`` was accepted: the env, the replay and the MLflow run were
created, and the first update ran out of memory.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
import torch

from shiftnorm.config.compose import compose_config
from shiftnorm.config.memory import available_memory, batch_bytes_per_sample, encoder_activation_floats
from shiftnorm.config.validate import ConfigError, validate
from shiftnorm.nets.encoder import BatchNormConvEncoder, ConvEncoder

TINY = ["task.num_train_frames=2000", "agent.replay.capacity=2000"]


def _saved_bytes_per_sample(encoder: torch.nn.Module, image_size: int, batch: int = 2) -> int:
    """Bytes of the tensors autograd keeps for the backward of one encoder pass, per sample, counted
    by the hooks autograd calls for each saved tensor (each storage once; the weights left out)."""
    weights = {p.data_ptr() for p in encoder.parameters()}
    seen: dict[int, int] = {}

    def pack(t: torch.Tensor) -> torch.Tensor:
        storage = t.untyped_storage()
        if storage.data_ptr() not in weights:
            seen[storage.data_ptr()] = storage.nbytes()
        return t

    obs = torch.rand(batch, 9, image_size, image_size, requires_grad=True)
    with torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
        encoder(obs * 255.0).sum()
    return sum(seen.values()) // batch


@pytest.mark.parametrize("image_size", [84, 48])
@pytest.mark.parametrize("encoder_cls", [ConvEncoder, BatchNormConvEncoder])
def test_the_estimate_is_a_lower_bound_of_what_the_encoder_keeps(encoder_cls, image_size):
    """The conv outputs the estimate counts are no more than what autograd really keeps for one pass
    of the real encoders (DrQ-v2's and ShiftNorm's), and not a trivial fraction of it."""
    kept = _saved_bytes_per_sample(encoder_cls((9, image_size, image_size)), image_size)
    counted = encoder_activation_floats(image_size) * 4
    assert counted <= kept <= 4 * counted, (counted, kept)
    # 84x84: conv outputs of 41, 39, 37, 35 pixels a side, 32 channels each, as floats
    if image_size == 84:
        assert counted == 32 * (41**2 + 39**2 + 37**2 + 35**2) * 4


def test_a_batch_that_cannot_fit_is_refused_naming_the_key_and_the_largest_that_fits():
    free, where = available_memory("device", "cpu")
    cfg = compose_config([*TINY, "agent.replay.batch_size=1000000"])
    with pytest.raises(ConfigError) as refused:
        validate(cfg)
    [line] = [e for e in refused.value.errors if e.startswith("agent.replay.batch_size=")]
    assert line.startswith("agent.replay.batch_size=1000000: one update would need at least ")
    assert f"but {where} has" in line
    largest = int(line.rsplit("at most ", 1)[1].split()[0])
    # 84x84, 3 stacked RGB frames (9 x 84 x 84 = 63504 values): obs and next_obs as bytes and as floats,
    # and the conv outputs as floats
    per_sample = 2 * 63504 + 2 * 63504 * 4 + 32 * (41**2 + 39**2 + 37**2 + 35**2) * 4
    assert per_sample == batch_bytes_per_sample(84, 3)
    assert abs(largest - free // per_sample) <= free // per_sample // 100  # free memory moves a little
    # the default batch, and the largest one the line allows, pass this check
    validate(compose_config(TINY))
    fits = compose_config(
        [*TINY, f"agent.replay.batch_size={largest // 2}", f"agent.replay.capacity={largest}"]
    )
    errors = []
    try:
        validate(fits, on_this_machine=True)
    except ConfigError as exc:
        errors = exc.errors
    assert not [e for e in errors if e.startswith("agent.replay.batch_size=")], errors


@pytest.mark.system
def test_train_refuses_a_huge_batch_with_one_line_exit_2_and_writes_nothing(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    proc = subprocess.run(
        [sys.executable, "-m", "shiftnorm.train", "agent.replay.batch_size=1000000"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith(
        "shiftnorm-train: invalid config: agent.replay.batch_size=1000000: one update would need at least "
    ), lines
    assert "Traceback" not in proc.stderr
    assert list(tmp_path.iterdir()) == []
