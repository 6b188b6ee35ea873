"""End-to-end cost: env frames/s of a short real training run per (agent, mode), no evaluation.

The run is shiftnorm-train's own (the stream, env stepping, acting, replay, updates through
Lightning), measured from the end of its first update to the end of its last, so that start-up,
seed frames and the first update's compilation stay out of the figure.
"""

from __future__ import annotations

import logging
import time
from typing import Any

import lightning as L
from omegaconf import DictConfig
from torch.utils.data import DataLoader

from shiftnorm.agents.online import OnlineAgent
from shiftnorm.bench.measure import short_error, sync, with_ratios
from shiftnorm.bench.modes import mode_overrides, unavailable
from shiftnorm.bench.trainer import bench_trainer
from shiftnorm.config.compose import compose_config

log = logging.getLogger(__name__)


class FrameClock(L.Callback):
    """Env frames and wall time from the end of the first update to the end of the last."""

    def __init__(self) -> None:
        self.marks: list[tuple[float, int]] = []

    def on_train_batch_start(self, trainer: L.Trainer, *args: Any) -> None:
        self.step = trainer.global_step

    def on_train_batch_end(self, trainer: L.Trainer, pl_module: OnlineAgent, *args: Any) -> None:
        sync()
        if trainer.global_step > self.step:  # an update ran (not the step that met the frame budget)
            self.marks.append((time.perf_counter(), pl_module.frames))


def e2e_config(
    agent_name: str,
    mode: str,
    task: str,
    batch_size: int | None,
    updates: int,
    seed_frames: int,
    capacity: int,
) -> DictConfig:
    """The run's config, its frame budget just long enough for ``updates + 1`` updates after the seed frames.

    ``seed_frames`` is rounded down to whole env steps (at least one), as the run counts them.
    """
    batch = [f"agent.replay.batch_size={batch_size}"] if batch_size else []  # else the agent's
    cfg = compose_config([f"agent={agent_name}", f"task={task}", *batch, *mode_overrides(mode)])
    repeat = cfg.task.action_repeat
    per_update = cfg.agent.loop.update_every_steps * repeat
    seed_frames = max(seed_frames // repeat, 1) * repeat
    cfg.agent.loop.num_seed_frames = seed_frames
    cfg.task.num_train_frames = seed_frames + (updates + 1) * per_update
    cfg.agent.replay.capacity = capacity
    cfg.eval_every_frames = 0  # the paper also evaluates; see docs/benchmarks.md
    return cfg


def bench_e2e(
    agents: list[str],
    modes: list[str],
    task: str,
    batch_size: int | None,
    updates: int,
    seed_frames: int,
    capacity: int,
) -> dict[str, Any]:
    """Env frames/s of a short real run per (agent, mode), measured over its updates after the first."""
    from shiftnorm.train import build  # here: only this section needs the training entry point

    rows: list[dict[str, Any]] = []
    for agent_name in agents:
        agent_rows: list[dict[str, Any]] = []
        for mode in modes:
            row: dict[str, Any] = {"agent": agent_name, "mode": mode, "status": unavailable(mode) or "ok"}
            agent_rows.append(row)
            if row["status"] != "ok":
                continue
            try:
                cfg = e2e_config(agent_name, mode, task, batch_size, updates, seed_frames, capacity)
                seed_frames = cfg.agent.loop.num_seed_frames  # the result reports the rounded figure
                row["batch_size"] = cfg.agent.replay.batch_size
                agent, stream = build(cfg)
                clock = FrameClock()
                bench_trainer(str(cfg.trainer.precision), [clock]).fit(
                    agent, DataLoader(stream, batch_size=None)
                )
                (t0, f0), (t1, f1) = clock.marks[0], clock.marks[-1]
                row |= {"frames_per_s": (f1 - f0) / (t1 - t0), "frames": f1 - f0, "seconds": t1 - t0}
            except Exception as exc:  # reported per mode, the others go on
                row["status"] = short_error(exc)
            log.info("e2e: %s %s %s", agent_name, mode, row.get("frames_per_s", row["status"]))
        base = next((r for r in agent_rows if r["mode"] == "fp32"), None)
        with_ratios(agent_rows, "frames_per_s", base.get("frames_per_s") if base else None)
        rows += agent_rows
    return {
        "task": task,
        "batch_size": batch_size or "each agent's own",
        "updates": updates,
        "seed_frames": seed_frames,
        "evaluation": "none",
        "rows": rows,
    }
