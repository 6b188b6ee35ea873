"""What the stream hands to ``training_step``: a replay sample as tensors plus the run's progress."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import torch

from shiftnorm.replay.sampler import TransitionArrays


@dataclass
class EpisodeRecord:
    frame: int  # env frames when the episode ended
    reward: float
    length_frames: int


@dataclass
class EvalRecord:
    frame: int  # env frames when the evaluation ran
    episode_reward: float  # mean over the evaluation episodes
    episode_length_frames: float
    num_episodes: int
    # the eval env's RandomState when this evaluation began: a later run of the same episodes
    # (shiftnorm-eval last_eval=true) starts from it
    env_random_state: tuple | None = None
    # the acting weights it used, when they are not the agent's weights on arrival (concurrent
    # evaluation: training has moved on by then); None: they are
    weights: dict | None = None


@dataclass
class Batch:
    obs: torch.Tensor  # uint8 (B, 3k, H, W)
    action: torch.Tensor  # float32 (B, A)
    reward: torch.Tensor  # float32 (B, 1): n-step discounted return
    discount: torch.Tensor  # float32 (B, 1): gamma^n * prod of env discounts
    next_obs: torch.Tensor  # uint8 (B, 3k, H, W)
    frames: int  # env frames collected so far (the unit of every MLflow step)
    env_steps: int  # frames // action_repeat; drives the exploration schedule, as in DrQ-v2
    episodes: list[EpisodeRecord] = field(default_factory=list)  # finished since the previous batch
    evals: list[EvalRecord] = field(default_factory=list)  # evaluations since the previous batch
    collect_fps: float = 0.0  # env frames per second of wall time since the previous batch
    at_episode_boundary: bool = False  # the block ended an episode: a checkpoint may be taken now

    @classmethod
    def from_arrays(cls, arrays: TransitionArrays, **progress) -> Batch:
        return cls(  # as_tensor: shares numpy memory, and keeps a replay's torch frames where they are
            obs=torch.as_tensor(arrays.obs),
            action=torch.from_numpy(arrays.action),
            reward=torch.from_numpy(arrays.reward),
            discount=torch.from_numpy(arrays.discount),
            next_obs=torch.as_tensor(arrays.next_obs),
            **progress,
        )

    def to(self, device: torch.device | str) -> Batch:
        move = {
            k: getattr(self, k).to(device, non_blocking=True)
            for k in ("obs", "action", "reward", "discount", "next_obs")
        }
        return replace(self, **move)
