"""Incremental persistence of a FrameRingStorage: one append-only segment file per checkpoint.

A checkpoint at ``num_added = N`` writes only the time steps added since the previous checkpoint,
as ``seg_<start>_<end>.npz`` (written to a temporary name, flushed, renamed). Restoring to N reads
the segments that cover the last ``capacity`` positions before N, so a checkpoint never rewrites
the whole replay, and segments nothing can need any more are pruned.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from shiftnorm.replay.storage import FrameRingStorage

_SEGMENT = re.compile(r"seg_(\d{12})_(\d{12})\.npz$")
_FIELDS = ("frames", "actions", "rewards", "discounts", "episode_steps")


def fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class ReplayArchive:
    def __init__(self, directory: Path) -> None:
        self.directory = Path(directory)

    def segments(self) -> list[tuple[int, int, Path]]:
        if not self.directory.exists():
            return []
        found = []
        for path in self.directory.iterdir():
            match = _SEGMENT.match(path.name)
            if match:
                found.append((int(match.group(1)), int(match.group(2)), path))
        return sorted(found)

    def write(self, storage: FrameRingStorage, start: int) -> Path | None:
        """Persist positions [max(start, oldest), num_added) as one segment; returns its path."""
        start = max(start, storage.oldest)
        end = storage.num_added
        if end <= start:
            return None
        self.directory.mkdir(parents=True, exist_ok=True)
        slots = np.arange(start, end) % storage.capacity
        path = self.directory / f"seg_{start:012d}_{end:012d}.npz"
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "wb") as f:
            np.savez(f, **{name: storage.read(name, slots) for name in _FIELDS})
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        fsync_dir(self.directory)
        return path

    def restore(self, storage: FrameRingStorage, num_added: int, next_episode_step: int) -> None:
        """Refill ``storage`` so that it holds exactly what it held when ``num_added`` was reached."""
        if storage.num_added != 0:
            raise ValueError("restore into an empty storage only")
        oldest = max(0, num_added - storage.capacity)
        needed = [(s, e, p) for s, e, p in self.segments() if e <= num_added and e > oldest]
        covered = oldest
        for start, end, path in needed:
            if start > covered:
                break
            with np.load(path) as data:
                lo = max(start, covered)
                positions = np.arange(lo, end)
                for name in _FIELDS:
                    storage.write(name, positions % storage.capacity, data[name][lo - start :])
            covered = end
        if covered != num_added:
            raise ValueError(
                f"replay segments in {self.directory} cover positions up to {covered}, the checkpoint needs "
                f"[{oldest}, {num_added})"
            )
        storage.num_added = num_added
        storage._next_episode_step = next_episode_step

    def drop_after(self, num_added: int) -> None:
        """Remove segments written after ``num_added`` (from a run continued past a checkpoint)."""
        for start, _, path in self.segments():
            if start >= num_added:
                path.unlink()

    def prune(self, keep_from: int) -> None:
        """Remove segments that end at or before ``keep_from`` (no kept checkpoint reads them)."""
        for _, end, path in self.segments():
            if end <= keep_from:
                path.unlink()
