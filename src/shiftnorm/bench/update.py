"""Update cost: median seconds per update per (agent, mode), on fixed batches of real transitions.

Every (agent, mode) pair runs round-robin, one update each per round, so a change in machine load
hits all of them alike; a mode that fails is reported with its error and the others go on.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Any

import hydra
import lightning as L
import numpy as np
import torch
from omegaconf import DictConfig
from torch.utils.data import DataLoader

from shiftnorm.agents.execution import apply_execution
from shiftnorm.agents.online import OnlineAgent
from shiftnorm.bench.measure import short_error, sync, with_ratios
from shiftnorm.bench.modes import mode_overrides, unavailable
from shiftnorm.bench.recording import RecordedSteps
from shiftnorm.bench.trainer import bench_trainer
from shiftnorm.config.compose import compose_config
from shiftnorm.data.batch import Batch
from shiftnorm.data.fixed_batches import FixedBatches
from shiftnorm.replay.sampler import NStepSampler
from shiftnorm.replay.storage import FrameRingStorage

log = logging.getLogger(__name__)


class UpdateTimer(L.Callback):
    """Wall time of each training_step that updated (the one that meets the end of the data doesn't)."""

    def __init__(self) -> None:
        self.times: list[float] = []

    def on_train_batch_start(self, trainer: L.Trainer, *args: Any) -> None:
        sync()
        self.start, self.step = time.perf_counter(), trainer.global_step

    def on_train_batch_end(self, trainer: L.Trainer, *args: Any) -> None:
        sync()
        if trainer.global_step > self.step:
            self.times.append(time.perf_counter() - self.start)


@dataclass
class ModeRun:
    """One agent under one mode: its config, its agent (kept across fits), its status and timings."""

    agent_name: str
    mode: str
    cfg: DictConfig
    agent: OnlineAgent | None = None
    status: str = "ok"
    warmup_s: float | None = None
    times: list[float] = field(default_factory=list)

    def fit(self, batches: list[Batch]) -> list[float]:
        """Fit the agent on ``batches``; returns the seconds of each update."""
        timer = UpdateTimer()
        bench_trainer(str(self.cfg.trainer.precision), [timer]).fit(
            self.agent, DataLoader(FixedBatches(batches), batch_size=None)
        )
        return timer.times


def make_agent(cfg: DictConfig, obs_shape: tuple[int, ...], action_shape: tuple[int, ...]) -> OnlineAgent:
    """The agent of ``cfg`` under its execution mode (channels_last, torch.compile)."""
    agent = hydra.utils.instantiate(cfg.agent.model, obs_shape=obs_shape, action_shape=action_shape)
    return apply_execution(agent, cfg.perf.channels_last, cfg.perf.compile, cfg.perf.compile_mode)


def sample_batches(rec: RecordedSteps, batch_size: int, n: int) -> list[Batch]:
    """``n`` replay samples of the recording, carrying the progress of a run a million frames in."""
    storage = FrameRingStorage(len(rec.steps) + 1, rec.frame_shape, rec.action_shape)
    rec.fill(storage, len(rec.steps))
    sampler, rng = NStepSampler(3, 0.99, 3), np.random.default_rng(0)
    return [
        Batch.from_arrays(sampler.sample(storage, batch_size, rng), frames=10**6, env_steps=5 * 10**5)
        for _ in range(n)
    ]


def _warmed_up(
    agent_name: str, mode: str, task: str, batch_size: int, first_batch: Batch, action_shape: tuple[int, ...]
) -> ModeRun:
    """A run built and fitted once, untimed: oneDNN/cuDNN plans, torch.compile's compilation."""
    cfg = compose_config(
        [f"agent={agent_name}", f"task={task}", f"agent.replay.batch_size={batch_size}"]
        + mode_overrides(mode)
    )
    run = ModeRun(agent_name, mode, cfg)
    run.status = unavailable(mode) or "ok"
    if run.status == "ok":
        try:
            torch.manual_seed(0)  # every mode starts from the same weights
            run.agent = make_agent(cfg, tuple(first_batch.obs.shape[1:]), action_shape)
            start = time.perf_counter()
            run.fit([first_batch])
            run.warmup_s = time.perf_counter() - start
        except Exception as exc:  # reported per mode, the others go on
            run.status, run.agent = short_error(exc), None
    log.info("updates: %s %s warm-up %s", agent_name, mode, run.warmup_s or run.status)
    return run


def _row(run: ModeRun) -> dict[str, Any]:
    return {
        "agent": run.agent_name,
        "mode": run.mode,
        "status": run.status,
        "seconds_per_update": float(np.median(run.times)) if run.status == "ok" and run.times else None,
        "samples": [round(t, 6) for t in run.times],
        "warmup_s": run.warmup_s,
    }


def bench_updates(
    rec: RecordedSteps, agents: list[str], modes: list[str], task: str, batch_size: int, updates: int
) -> dict[str, Any]:
    """Median seconds per update per (agent, mode), after a warm-up of each.

    Every (agent, mode) pair takes one update per round, all pairs round-robin, so a change in this
    shared machine's speed hits every figure alike: ``ratio`` (to the agent's fp32) and
    ``ratio_to_first_agent`` (to the first agent's figure in the same mode, e.g. ShiftNorm / DrQ-v2)
    compare figures taken at the same moments.
    """
    batches = sample_batches(rec, batch_size, updates + 1)  # the first is the warm-up's
    runs = [
        _warmed_up(agent_name, mode, task, batch_size, batches[0], rec.action_shape)
        for agent_name in agents
        for mode in modes
    ]
    for i in range(updates):
        for run in runs:
            if run.status != "ok":
                continue
            try:
                run.times += run.fit(batches[1 + i : 2 + i])
            except Exception as exc:
                run.status, run.agent = short_error(exc), None
    for run in runs:
        run.agent = None
    rows = [_row(run) for run in runs]
    for agent_name in agents:
        agent_rows = [r for r in rows if r["agent"] == agent_name]
        base = next((r for r in agent_rows if r["mode"] == "fp32"), None)
        with_ratios(agent_rows, "seconds_per_update", base["seconds_per_update"] if base else None)
    for mode in modes:
        mode_rows = [r for r in rows if r["mode"] == mode]
        first = next((r for r in mode_rows if r["agent"] == agents[0]), None)
        baseline = first["seconds_per_update"] if first else None
        with_ratios(mode_rows, "seconds_per_update", baseline, ratio_key="ratio_to_first_agent")
    return {
        "batch_size": batch_size,
        "updates": updates,
        "baseline": "fp32",
        "first_agent": agents[0],
        "rows": rows,
    }
