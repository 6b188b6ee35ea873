"""The Lightning Trainer every bench fit runs under, and the silence around it."""

from __future__ import annotations

import logging
import warnings

import lightning as L


def bench_trainer(precision: str, callbacks: list[L.Callback]) -> L.Trainer:
    """One epoch over the data, on the best device, with no logging, checkpoints or progress bar."""
    return L.Trainer(
        max_epochs=1,
        accelerator="auto",
        devices=1,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        precision=precision,
        callbacks=callbacks,
    )


def quiet_lightning() -> None:
    """Lightning prints several lines per fit; the bench fits hundreds of times."""
    warnings.filterwarnings("ignore", module="lightning")
    warnings.filterwarnings("ignore", message=".*dataloader_iter.*")
    for name in ("lightning.pytorch", "lightning.fabric", "lightning"):
        logging.getLogger(name).setLevel(logging.ERROR)
