"""Run real agent updates on synthetic replay batches (no env), for update-level tests."""

from __future__ import annotations

import lightning as L
import torch
from torch.utils.data import DataLoader

from shiftnorm.data.batch import Batch
from shiftnorm.data.fixed_batches import FixedBatches

Batches = FixedBatches  # the name the tests import


def random_batch(
    obs_shape, action_dim: int, batch_size: int = 8, seed: int = 0, frames: int = 10_000
) -> Batch:
    g = torch.Generator().manual_seed(seed)
    return Batch(
        obs=torch.randint(0, 256, (batch_size, *obs_shape), generator=g, dtype=torch.uint8),
        action=torch.rand(batch_size, action_dim, generator=g) * 2 - 1,
        reward=torch.rand(batch_size, 1, generator=g),
        discount=torch.full((batch_size, 1), 0.99**3),
        next_obs=torch.randint(0, 256, (batch_size, *obs_shape), generator=g, dtype=torch.uint8),
        frames=frames,
        env_steps=frames // 2,
    )


def fit_on(agent: L.LightningModule, batches: list[Batch]) -> L.Trainer:
    trainer = L.Trainer(
        max_epochs=1,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        accelerator="cpu",
    )
    trainer.fit(agent, DataLoader(FixedBatches(batches), batch_size=None))
    return trainer
