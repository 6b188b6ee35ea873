"""Uniform sampling of valid n-step transitions from a FrameRingStorage, vectorized.

Transition at logical position p (DrQ-v2's ``idx - 1``):
  obs      = frames p-k+1 .. p of p's episode (k = frame stack), the episode's first frame repeated
             when p is closer than k-1 steps to the episode start;
  action   = action stored at p+1;
  reward   = sum_{i<n} gamma^i * prod_{j<i} d_{p+1+j} * r_{p+1+i}   (DrQ-v2's n-step bookkeeping);
  discount = gamma^n * prod_{i<n} d_{p+1+i};
  next_obs = the stack at p+n.
p is valid when p+1 .. p+n lie in p's episode and every frame either stack reads is still stored.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from shiftnorm.replay.storage import FrameRingStorage


@dataclass
class TransitionArrays:
    obs: np.ndarray | torch.Tensor  # uint8 (B, 3k, H, W); a tensor where the storage keeps torch frames
    action: np.ndarray  # float32 (B, A)
    reward: np.ndarray  # float32 (B, 1)
    discount: np.ndarray  # float32 (B, 1)
    next_obs: np.ndarray | torch.Tensor  # uint8 (B, 3k, H, W)


class NStepSampler:
    def __init__(self, nstep: int, discount: float, frame_stack: int, max_rounds: int = 64) -> None:
        if nstep < 1:
            raise ValueError(f"nstep must be >= 1, got {nstep}")
        self.nstep = nstep
        self.gamma = discount
        self.frame_stack = frame_stack
        self.max_rounds = max_rounds

    def valid(self, storage: FrameRingStorage, positions: np.ndarray) -> np.ndarray:
        """Boolean mask: which logical positions start a complete n-step transition."""
        cap, n, k = storage.capacity, self.nstep, self.frame_stack
        in_range = (positions >= storage.oldest) & (positions + n < storage.num_added)
        pos = np.where(in_range, positions, storage.oldest)  # keep lookups in bounds
        step0 = storage.episode_steps[pos % cap]
        stepn = storage.episode_steps[(pos + n) % cap]
        same_episode = stepn == step0 + n
        # the oldest frame obs reads (the episode start, or k-1 back) must not have been evicted
        stack_kept = pos - np.minimum(step0, k - 1) >= storage.oldest
        return in_range & same_episode & stack_kept

    def sample_positions(
        self, storage: FrameRingStorage, batch_size: int, rng: np.random.Generator
    ) -> np.ndarray:
        """Uniform over valid positions, by rejection in whole-batch rounds (no per-index Python loop)."""
        low, high = storage.oldest, storage.num_added - self.nstep  # candidates in [low, high)
        if high <= low:
            raise ValueError(f"replay holds {len(storage)} steps: too few for {self.nstep}-step transitions")
        chosen = np.empty(0, dtype=np.int64)
        for _ in range(self.max_rounds):
            candidates = rng.integers(low, high, size=2 * batch_size)
            chosen = np.concatenate([chosen, candidates[self.valid(storage, candidates)]])
            if len(chosen) >= batch_size:
                return chosen[:batch_size]
        raise ValueError("could not find enough valid transitions in the replay (is an episode long enough?)")

    def stack_positions(self, storage: FrameRingStorage, positions: np.ndarray) -> np.ndarray:
        """(B, k) logical positions of the frames that make the stack at each position, oldest first."""
        k = self.frame_stack
        back = np.arange(k - 1, -1, -1)  # k-1, ..., 0
        steps = storage.episode_steps[positions % storage.capacity]
        return positions[:, None] - np.minimum(back[None, :], steps[:, None])

    def gather_stacks(self, storage: FrameRingStorage, positions: np.ndarray) -> np.ndarray | torch.Tensor:
        """(B, k*C, H, W) uint8 stacks, a numpy array or a torch tensor where the storage keeps frames."""
        idx = self.stack_positions(storage, positions) % storage.capacity
        frames = storage.gather_frames(idx)  # (B, k, C, H, W)
        b, k, c, h, w = frames.shape
        return frames.reshape(b, k * c, h, w)

    def gather(self, storage: FrameRingStorage, positions: np.ndarray) -> TransitionArrays:
        cap, n = storage.capacity, self.nstep
        following = (positions[:, None] + np.arange(1, n + 1)[None, :]) % cap  # (B, n): p+1 .. p+n
        rewards = storage.rewards[following]
        discounts = storage.discounts[following]
        # weight of r_{p+1+i}: gamma^i * prod_{j<i} d_{p+1+j}
        running = np.cumprod(self.gamma * discounts, axis=1)
        weights = np.concatenate([np.ones((len(positions), 1), np.float32), running[:, :-1]], axis=1)
        reward = (weights * rewards).sum(axis=1, keepdims=True).astype(np.float32)
        discount = running[:, -1:].astype(np.float32)
        return TransitionArrays(
            obs=self.gather_stacks(storage, positions),
            action=storage.actions[following[:, 0]],
            reward=reward,
            discount=discount,
            next_obs=self.gather_stacks(storage, positions + n),
        )

    def sample(
        self, storage: FrameRingStorage, batch_size: int, rng: np.random.Generator
    ) -> TransitionArrays:
        return self.gather(storage, self.sample_positions(storage, batch_size, rng))
