"""Preallocated ring of time steps that stores each observed frame once.

Slot ``i`` holds the newest frame of time step ``i`` together with the action, reward and discount
that led to it (zeros/0/1 at an episode's first step, as DrQ-v2 stores them) and the step's index
within its episode. Frame stacks and n-step returns are rebuilt from these at sample time by the
sampler, so one transition costs about one frame (3x84x84 bytes) instead of two stacks.

Positions are *logical*: the i-th time step ever added has position i and lives in slot
``i % capacity``; positions below ``num_added - capacity`` have been evicted.

Where the frames live (``frames_on``) is an execution choice; samples are the same in every case:
- ``host``: a numpy array (the default);
- ``pinned``: a torch uint8 tensor in page-locked host memory when CUDA is available (pageable
  otherwise); batches are gathered into page-locked buffers, so their copy to the GPU is asynchronous;
- ``device``: a torch uint8 tensor on ``device`` (10^6 frames of 84x84 RGB take 21 GB): batches are
  gathered on the GPU and no image crosses the bus after it was added.
Actions, rewards, discounts and episode steps stay in numpy, where the sampler computes indices.
"""

from __future__ import annotations

import numpy as np
import torch

FRAME_LOCATIONS = ("host", "pinned", "device")


class FrameRingStorage:
    def __init__(
        self,
        capacity: int,
        frame_shape: tuple[int, ...],
        action_shape: tuple[int, ...],
        frames_on: str = "host",
        device: torch.device | str = "cpu",
    ) -> None:
        if capacity < 1:
            raise ValueError(f"replay capacity must be >= 1, got {capacity}")
        if frames_on not in FRAME_LOCATIONS:
            raise ValueError(f"frames_on={frames_on!r}: allowed {', '.join(FRAME_LOCATIONS)}")
        self.capacity = capacity
        self.frames_on = frames_on
        self.frames: np.ndarray | torch.Tensor
        self._pin = frames_on == "pinned" and torch.cuda.is_available()
        if frames_on == "host":
            self.frames = np.empty((capacity, *frame_shape), dtype=np.uint8)
        else:
            where = torch.device("cpu") if frames_on == "pinned" else torch.device(device)
            self.frames = torch.empty(
                (capacity, *frame_shape), dtype=torch.uint8, device=where, pin_memory=self._pin
            )
        self.actions = np.empty((capacity, *action_shape), dtype=np.float32)
        self.rewards = np.empty((capacity,), dtype=np.float32)
        self.discounts = np.empty((capacity,), dtype=np.float32)
        self.episode_steps = np.empty((capacity,), dtype=np.int64)  # 0 at an episode's first step
        self.num_added = 0
        self._next_episode_step = 0

    def add(self, frame: np.ndarray, action: np.ndarray, reward: float, discount: float, first: bool) -> None:
        slot = self.num_added % self.capacity
        if frame.shape != self.frames.shape[1:] or np.shape(action) != self.actions.shape[1:]:
            raise ValueError(
                f"frame {frame.shape} / action {np.shape(action)} do not match the storage's "
                f"{self.frames.shape[1:]} / {self.actions.shape[1:]}"
            )
        if not first and self.num_added == 0:
            raise ValueError("the first time step added to the replay must start an episode (first=True)")
        episode_step = 0 if first else self._next_episode_step
        self.frames[slot] = frame if isinstance(self.frames, np.ndarray) else torch.from_numpy(frame)
        self.actions[slot] = action
        self.rewards[slot] = reward
        self.discounts[slot] = discount
        self.episode_steps[slot] = episode_step
        self._next_episode_step = episode_step + 1
        self.num_added += 1

    @property
    def oldest(self) -> int:
        """Logical position of the oldest time step still stored."""
        return max(0, self.num_added - self.capacity)

    def __len__(self) -> int:
        return self.num_added - self.oldest

    @property
    def bytes_per_step(self) -> int:
        """Bytes of storage per time step (one frame + action, reward, discount, episode step)."""
        frames = self.frames
        frame_bytes = (
            frames.nbytes if isinstance(frames, np.ndarray) else frames.element_size() * frames.numel()
        )
        arrays = (self.actions, self.rewards, self.discounts, self.episode_steps)
        return (frame_bytes + sum(a.nbytes for a in arrays)) // self.capacity

    # --- access that works wherever the frames live ------------------------------------------
    def gather_frames(self, slots: np.ndarray) -> np.ndarray | torch.Tensor:
        """Frames at ``slots`` (any shape S): (*S, C, H, W), on the frames' own device."""
        if isinstance(self.frames, np.ndarray):
            return self.frames[slots]
        shape = (*slots.shape, *self.frames.shape[1:])
        if self.frames.device.type == "cpu":
            # numpy's gather on the tensor's memory: as fast as the host storage, and single-threaded
            # (torch's threaded index_select is slower when the env and other processes share the cores)
            if not self._pin:
                return torch.from_numpy(self.frames.numpy()[slots])
            out = torch.empty(shape, dtype=torch.uint8, pin_memory=True)  # from CUDA's cached host pool
            np.take(self.frames.numpy(), slots, axis=0, out=out.numpy())
            return out  # page-locked: its copy to the GPU is asynchronous
        index = torch.from_numpy(np.ascontiguousarray(slots).reshape(-1)).to(self.frames.device)
        return self.frames.index_select(0, index).view(shape)

    def read(self, name: str, slots: np.ndarray) -> np.ndarray:
        """Field ``name`` (frames, actions, rewards, discounts, episode_steps) at ``slots``, in numpy."""
        if name == "frames" and not isinstance(self.frames, np.ndarray):
            return self.gather_frames(slots).cpu().numpy()
        return getattr(self, name)[slots]

    def write(self, name: str, slots: np.ndarray, values: np.ndarray) -> None:
        """Set field ``name`` at ``slots`` from a numpy array (restoring from an archive)."""
        if name == "frames" and not isinstance(self.frames, np.ndarray):
            index = torch.from_numpy(np.asarray(slots).reshape(-1)).to(self.frames.device)
            self.frames[index] = torch.from_numpy(np.ascontiguousarray(values)).to(self.frames.device)
            return
        getattr(self, name)[slots] = values
