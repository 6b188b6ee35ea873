"""The uniform random policy as an agent (``agent=random``): the baseline of the learning check.

It runs through the same command, env, stream, replay and MLflow logging as a learning agent, so
its evaluation returns are measured exactly like theirs (same eval env, same seed, same frames), but
it never updates: every action, in training and in evaluation, is uniform on [-1, 1]^A.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import torch

from shiftnorm.agents.online import OnlineAgent


class RandomAgent(OnlineAgent):
    def __init__(
        self, obs_shape: tuple[int, int, int], action_shape: tuple[int], log_every_frames: int = 1000
    ) -> None:
        super().__init__(log_every_frames=log_every_frames)
        self.save_hyperparameters(logger=False)
        self.action_dim = action_shape[0]
        # seeded by the run's seed (train.build calls seed_everything before building the agent)
        self.rng = np.random.default_rng(int(torch.randint(0, 2**31 - 1, ()).item()))

    def configure_optimizers(self) -> None:
        return None  # nothing to learn

    def act(self, obs: np.ndarray, env_step: int, eval_mode: bool) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, self.action_dim).astype(np.float32)

    def training_step(self, dataloader_iter: Iterator) -> None:
        batch = self.next_batch(dataloader_iter)  # logs the episodes and evaluations it carries
        self.record({"train/batch_reward": batch.reward.mean()}, batch.frames)

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        super().on_save_checkpoint(checkpoint)
        checkpoint["random_policy_rng"] = self.rng.bit_generator.state

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        super().on_load_checkpoint(checkpoint)
        self.rng.bit_generator.state = checkpoint["random_policy_rng"]
