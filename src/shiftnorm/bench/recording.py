"""Real env time steps recorded once and replayed into any storage (the replay and update benches).

Recording once means every frame location and every mode is fed the same transitions, and env
stepping stays out of the replay and update timings.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from shiftnorm.bench.measure import sync
from shiftnorm.config.compose import compose_config
from shiftnorm.envs.dmc import DMCPixels
from shiftnorm.replay.storage import FrameRingStorage


@dataclass
class RecordedSteps:
    """Real env time steps (frame, action, reward, discount, first), replayed into any storage."""

    frame_shape: tuple[int, ...]
    action_shape: tuple[int, ...]
    steps: list[tuple[np.ndarray, np.ndarray, float, float, bool]] = field(default_factory=list)

    def fill(self, storage: FrameRingStorage, n: int) -> float:
        """Add ``n`` steps (cycling through the recording); returns seconds per add."""
        start = time.perf_counter()
        for i in range(n):
            frame, action, reward, discount, first = self.steps[i % len(self.steps)]
            storage.add(frame, action, reward, discount, first or storage.num_added == 0)
        sync()
        return (time.perf_counter() - start) / n


def record_steps(task: str, steps: int, seed: int = 0) -> RecordedSteps:
    """``steps`` time steps of ``task`` under uniform random actions, episode starts included."""
    cfg = compose_config([f"task={task}"])
    env = DMCPixels(
        task, seed=seed, action_repeat=cfg.task.action_repeat, image_size=cfg.env.image_size,
        camera_id=cfg.task.camera_id,
    )  # fmt: skip
    rng = np.random.default_rng(seed)
    rec = RecordedSteps((3, env.image_size, env.image_size), env.action_shape)
    ts = env.reset()
    rec.steps.append((ts.frame, ts.action, ts.reward, ts.discount, True))
    while len(rec.steps) < steps:
        ts = env.step(rng.uniform(-1, 1, env.action_shape).astype(np.float32))
        rec.steps.append((ts.frame, ts.action, ts.reward, ts.discount, False))
        if ts.last:
            ts = env.reset()
            rec.steps.append((ts.frame, ts.action, ts.reward, ts.discount, True))
    return rec
