"""What every agent LightningModule shares: pulling its own batch, acting, frame-stepped logging.

``training_step(dataloader_iter)`` pulls the batch itself, so Lightning does not fetch one batch
ahead: the env steps behind each batch are collected with the policy as updated by the previous
batch, as in DrQ-v2's loop. Metrics are averaged between logging points and sent to the logger with
env frames as the step (``self.log`` would step them by batch count).
"""

from __future__ import annotations

import warnings
from collections import defaultdict
from collections.abc import Iterator
from contextlib import contextmanager

import lightning as L
import numpy as np
import torch
from torch import nn

from shiftnorm.agents.execution import mark_cuda_graph_step
from shiftnorm.data.batch import Batch, EvalRecord

# Lightning flags the dataloader_iter signature as experimental at every fit; it is this design's choice.
warnings.filterwarnings("ignore", message=".*dataloader_iter.*")


def soft_update(target: nn.Module, online: nn.Module, tau: float) -> None:
    """target <- (1 - tau) * target + tau * online (DrQ-v2's soft_update_params).

    Floating-point buffers (BatchNorm running statistics) follow the same average; DrQ-v2's
    networks have none, so for DrQ-v2 this is exactly its parameter-only update.
    """
    with torch.no_grad():
        for t, o in zip(target.parameters(), online.parameters(), strict=True):
            t.lerp_(o, tau)
        for t, o in zip(target.buffers(), online.buffers(), strict=True):
            if t.is_floating_point():
                t.lerp_(o, tau)


@contextmanager
def evaluation_mode(module: nn.Module) -> Iterator[None]:
    """Eval mode (BatchNorm on running statistics) for acting, restoring the previous mode after."""
    was_training = module.training
    module.train(False)
    try:
        yield
    finally:
        module.train(was_training)


class OnlineAgent(L.LightningModule):
    """Base for agents fed by OnlineStream. Subclasses implement ``act`` and ``training_step``."""

    def __init__(self, log_every_frames: int = 1000) -> None:
        super().__init__()
        self.automatic_optimization = False
        self.log_every_frames = log_every_frames
        self._sums: dict[str, torch.Tensor | float] = defaultdict(float)
        self._counts: dict[str, int] = defaultdict(int)
        self._next_log_frame = 0
        self._last_logged: dict[str, float] = {}  # the latest flushed means, e.g. for inspection
        # progress, read by the progress bar
        self.frames = 0
        self.fps = 0.0
        self.last_train_reward: float | None = None
        self.last_eval_reward: float | None = None
        self.at_episode_boundary = False  # the latest batch's block ended an episode
        # the latest evaluation: its frame, mean return, episodes, the eval env's RandomState when it
        # began and the weights it acted with (kept in checkpoints: shiftnorm-eval last_eval=true)
        self.last_eval: dict | None = None
        self.cuda_graph_steps = False  # set by shiftnorm.agents.execution for compile_mode reduce-overhead

    # --- acting -----------------------------------------------------------------------------
    def act(self, obs: np.ndarray, env_step: int, eval_mode: bool) -> np.ndarray:
        raise NotImplementedError

    def _obs_tensor(self, obs: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(obs, device=self.device).unsqueeze(0).float()

    # --- the batch ------------------------------------------------------------------------------
    def next_batch(self, dataloader_iter: Iterator) -> Batch:
        """Pull the next batch (StopIteration at the frame budget ends the epoch) and log its news."""
        batch: Batch = next(dataloader_iter)
        if isinstance(batch, tuple):  # Lightning's fetcher yields (batch, batch_idx, dataloader_idx)
            batch = batch[0]
        mark_cuda_graph_step(self)
        self.frames, self.fps = batch.frames, batch.collect_fps
        self.at_episode_boundary = batch.at_episode_boundary
        for ep in batch.episodes:
            self.last_train_reward = ep.reward
            self.log_now(
                {"train/episode_reward": ep.reward, "train/episode_length_frames": ep.length_frames}, ep.frame
            )
        for ev in batch.evals:
            self.last_eval_reward = ev.episode_reward
            self.remember_evaluation(ev)
            self.log_now(
                {
                    "eval/episode_reward": ev.episode_reward,
                    "eval/episode_length_frames": ev.episode_length_frames,
                },
                ev.frame,
            )
        return batch.to(self.device)

    def remember_evaluation(self, ev: EvalRecord) -> None:
        """Called before this batch's update, so the weights now are the ones a sequential evaluation
        used; a concurrent one brings its snapshot's."""
        weights = ev.weights
        if weights is None:
            weights = {k: v.detach().to("cpu", copy=True) for k, v in self.state_dict().items()}
        self.last_eval = {
            "frame": ev.frame,
            "episode_reward": ev.episode_reward,
            "num_episodes": ev.num_episodes,
            "env_random_state": ev.env_random_state,
            "state_dict": weights,
        }

    # --- logging ---------------------------------------------------------------------------------
    def log_now(self, metrics: dict[str, float], frame: int) -> None:
        if self.logger is not None:
            self.logger.log_metrics(metrics, step=frame)

    def record(self, metrics: dict[str, torch.Tensor | float], frame: int) -> None:
        """Accumulate per-update metrics; every ``log_every_frames`` send their means at ``frame``.

        Tensors stay on the device until a flush; the one host sync per update is the check that
        every loss is finite (the NaN guard), which stops the run at the first bad update.
        """
        check_finite(metrics, frame)
        for key, value in metrics.items():
            self._sums[key] += value.detach() if isinstance(value, torch.Tensor) else value
            self._counts[key] += 1
        self._sums["perf/fps"] += self.fps
        self._counts["perf/fps"] += 1
        if frame >= self._next_log_frame:
            self.flush_metrics(frame)
            while self._next_log_frame <= frame:
                self._next_log_frame += self.log_every_frames

    def flush_metrics(self, frame: int) -> None:
        if self._counts:
            self._last_logged = {k: float(self._sums[k]) / self._counts[k] for k in self._sums}
            self.log_now(self._last_logged, frame)
        self._sums.clear()
        self._counts.clear()

    def on_train_end(self) -> None:
        self.flush_metrics(self.frames)  # the last partial interval

    # --- checkpoints: what an exact resume needs beyond the state_dict --------------------------
    def on_save_checkpoint(self, checkpoint: dict) -> None:
        checkpoint["online_agent"] = {
            "sums": dict(self._sums),
            "counts": dict(self._counts),
            "next_log_frame": self._next_log_frame,
            "frames": self.frames,
            "last_train_reward": self.last_train_reward,
            "last_eval_reward": self.last_eval_reward,
        }
        checkpoint["last_eval"] = self.last_eval

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        state = checkpoint["online_agent"]
        self._sums = defaultdict(float, state["sums"])
        self._counts = defaultdict(int, state["counts"])
        self._next_log_frame = state["next_log_frame"]
        self.frames = state["frames"]
        self.last_train_reward, self.last_eval_reward = state["last_train_reward"], state["last_eval_reward"]
        self.last_eval = checkpoint.get("last_eval")  # absent in checkpoints written before it existed


class NonFiniteLossError(FloatingPointError):
    def __init__(self, frame: int, key: str, value: float) -> None:
        super().__init__(f"{key} became {value} at frame {frame}")
        self.frame, self.key, self.value = frame, key, value


def check_finite(metrics: dict[str, torch.Tensor | float], frame: int) -> None:
    tensors = {k: v.detach() for k, v in metrics.items() if isinstance(v, torch.Tensor)}
    if tensors and bool(torch.isfinite(torch.stack([t.float().reshape(()) for t in tensors.values()])).all()):
        return
    for key, value in metrics.items():
        if not np.isfinite(float(value)):
            raise NonFiniteLossError(frame, key, float(value))
