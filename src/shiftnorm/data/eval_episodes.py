"""Evaluation episodes: the one acting rule of training's evaluations and of ``shiftnorm-eval``.

The policy acts deterministically (``eval_mode=True``: the actor's mean; ShiftNorm on the μ-shifted
image). ``record`` turns one episode's time steps into video frames; it must only read the env.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from shiftnorm.envs.dmc import DMCPixels, TimeStep

# policy(observation uint8 (3k, H, W), env_step, eval_mode) -> action float32 (A,)
Policy = Callable[[np.ndarray, int, bool], np.ndarray]


@dataclass
class Episodes:
    returns: list[float] = field(default_factory=list)  # one per episode
    steps: list[int] = field(default_factory=list)  # env steps per episode
    video: np.ndarray | None = None  # (T, H, W, 3) uint8 of the first episode, when recorded


def run_episodes(
    env: DMCPixels,
    policy: Policy,
    num_episodes: int,
    env_step: int,
    record: Callable[[TimeStep], np.ndarray] | None = None,
    before_episode: Callable[[int], None] | None = None,
) -> Episodes:
    """``num_episodes`` deterministic episodes on ``env``, continuing its RandomState; ``env_step``
    is the training step the policy is told (it acts on its mean, so only bookkeeping reads it)."""
    out = Episodes()
    frames: list[np.ndarray] = []
    for episode in range(num_episodes):
        if before_episode is not None:
            before_episode(episode)
        recording = record is not None and episode == 0
        ts = env.reset()
        if recording:
            frames.append(record(ts))
        total, steps = 0.0, 0
        while not ts.last:
            ts = env.step(policy(ts.observation, env_step, True))
            total += ts.reward
            steps += 1
            if recording:
                frames.append(record(ts))
        out.returns.append(total)
        out.steps.append(steps)
    if frames:
        out.video = np.stack(frames)
    return out
