"""The run's one progress bar: it counts env frames from the first one, and says which phase it is in."""

from __future__ import annotations

import io
import itertools
import re

import numpy as np
import pytest

from shiftnorm.data.stream import OnlineStream
from shiftnorm.envs.dmc import DMCPixels, RenderEffects
from shiftnorm.replay.sampler import NStepSampler
from shiftnorm.replay.storage import FrameRingStorage
from shiftnorm.runtime.progress import FrameProgressBar, summary_line


def _zero_policy(obs, env_step, eval_mode):
    return np.zeros(1, dtype=np.float32)


def _stream(num_seed_frames: int) -> OnlineStream:
    cheap = RenderEffects(
        shadows=False, reflections=False, multisampling=False
    )  # the bar is tested, not pixels
    env = DMCPixels("cartpole_swingup", seed=0, action_repeat=2, image_size=32, render=cheap)
    eval_env = DMCPixels("cartpole_swingup", seed=1, action_repeat=2, image_size=32, render=cheap)
    return OnlineStream(
        env,
        eval_env,
        FrameRingStorage(1000, (3, 32, 32), env.action_shape),
        NStepSampler(3, 0.99, 3),
        _zero_policy,
        batch_size=4,
        num_train_frames=10_000,
        num_seed_frames=num_seed_frames,
        update_every_steps=2,
        eval_every_frames=5000,
        num_eval_episodes=2,
        seed=0,
    )


@pytest.mark.system
def test_bar_counts_frames_through_seed_phase_and_evaluation():
    stream = _stream(num_seed_frames=40)
    out = io.StringIO()  # not a terminal: the bar redraws on a phase change, not on every step
    bar = FrameProgressBar(stream.num_train_frames, stream, file=out)
    bar.on_train_start(None, None)
    seen: list[tuple[str, int]] = []
    show = bar.show
    bar.show = lambda phase, frames: (seen.append((phase, frames)), show(phase, frames))  # type: ignore[method-assign]
    stream.progress = bar.show
    batches = list(itertools.islice(iter(stream), 3))
    # every env step is reported, from the first (no batch exists before the seed frames are in)
    train_steps = [f for p, f in seen if p in ("seed", "train")]
    assert train_steps == list(range(2, batches[-1].frames + 1, 2))
    assert [p for p, _ in seen[:2]] == ["eval 1/2", "eval 2/2"]  # the frame-0 evaluation, per episode
    assert {f for p, f in seen if p == "seed"} == set(range(2, 41, 2))
    assert min(f for p, f in seen if p == "train") == 42
    assert bar.bar.n == batches[-1].frames == stream.frames
    drawn = [m for m in re.findall(r"run \[([^\]]+)\]", out.getvalue())]
    phases = [p for p, _ in itertools.groupby(drawn)]
    assert phases == ["seed", "eval 1/2", "eval 2/2", "seed", "train"]
    bar.on_train_end(None, None)
    assert stream.progress is None and bar.bar is None


def test_summary_line_states_status_frames_time_rate_and_returns():
    stream = _stream(num_seed_frames=40)
    stream.last_eval_return, stream.last_train_return = 74.94, None
    line = summary_line("KILLED", 3000, 6000, 125.0, 2500, stream)
    assert line == (
        "KILLED at 3000/6000 frames after 2m05s (20.0 frames/s); last eval return 74.9, last train return -"
    )
