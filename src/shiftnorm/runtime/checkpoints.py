"""Checkpoints for an exact resume: taken at episode boundaries, written atomically, last N kept.

Layout, one folder per MLflow run under ``checkpoint.dir``::

    <checkpoint.dir>/<mlflow run id>/
        frame-000000100000.ckpt   Lightning checkpoint: networks, optimizers, loops, callback and stream state
        replay/seg_*.npz          the replay, one append-only segment per checkpoint
        STATUS                    FINISHED, FAILED or KILLED once the run has ended (absent while running)

A checkpoint is written to ``*.tmp``, flushed, fsynced and renamed, so a crash mid-write leaves the
previous checkpoint as the newest loadable one.
"""

from __future__ import annotations

import os
import random
import re
import threading
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader

from shiftnorm.data.stream import OnlineStream
from shiftnorm.replay.archive import fsync_dir

_CKPT = re.compile(r"frame-(\d{12})\.ckpt$")
RESUMABLE = (None, "KILLED")  # no STATUS yet (SIGKILL, a crash) or preempted


class StreamLoader(DataLoader):
    """DataLoader(batch_size=None) over the stream; Lightning saves and restores its state with it."""

    def __init__(self, stream: OnlineStream) -> None:
        # its own generator: creating the iterator must not draw from the global torch RNG
        super().__init__(stream, batch_size=None, num_workers=0, generator=torch.Generator())
        self.stream = stream

    def state_dict(self) -> dict[str, Any]:
        return self.stream.state_dict()

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.stream.load_state_dict(state)


def checkpoints_in(run_dir: Path) -> list[tuple[int, Path]]:
    if not run_dir.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in run_dir.iterdir() if (m := _CKPT.match(p.name))]
    return sorted(found)


def read_status(run_dir: Path) -> str | None:
    path = run_dir / "STATUS"
    return path.read_text().split()[0] if path.exists() else None


def clear_status(run_dir: Path) -> None:
    """A run that (re)starts is running: an earlier stop's STATUS (KILLED) no longer describes it."""
    (run_dir / "STATUS").unlink(missing_ok=True)


def write_status(run_dir: Path, status: str, detail: str = "") -> None:
    run_dir.mkdir(parents=True, exist_ok=True)
    tmp = run_dir / "STATUS.tmp"
    tmp.write_text(f"{status}\n{detail}\n")
    os.replace(tmp, run_dir / "STATUS")


def find_resumable(root: Path) -> Path | None:
    """The newest checkpoint of the newest unfinished run under ``root`` (one folder per run id)."""
    if not root.is_dir():
        return None
    candidates = []
    for run_dir in root.iterdir():
        ckpts = checkpoints_in(run_dir)
        if ckpts and read_status(run_dir) in RESUMABLE:
            candidates.append((ckpts[-1][1].stat().st_mtime, ckpts[-1][1]))
    return max(candidates)[1] if candidates else None


def resolve_resume(resume: str, root: Path) -> Path | None:
    """``resume`` = auto | never | a run folder | a .ckpt file -> the checkpoint file to load, or None."""
    if resume == "never":
        return None
    if resume == "auto":
        return find_resumable(root)
    path = Path(resume)
    if path.is_dir():
        ckpts = checkpoints_in(path)
        if not ckpts:
            raise FileNotFoundError(f"resume={resume}: no frame-*.ckpt checkpoint in that folder")
        return ckpts[-1][1]
    if not path.is_file():
        raise FileNotFoundError(f"resume={resume}: no such checkpoint file or folder")
    return path


def load_checkpoint_meta(path: Path, purpose: str = "resume") -> dict[str, Any]:
    """The parts of a checkpoint needed before building anything; raises ValueError if unreadable.
    ``purpose`` starts the error line (the key that named the file)."""
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # any unreadable file is reported the same way
        reason = exc.__class__.__name__
        raise ValueError(f"{purpose}: {path} is not a readable checkpoint ({reason})") from None
    if not isinstance(ckpt, dict) or "callbacks" not in ckpt or "state_dict" not in ckpt:
        raise ValueError(f"{purpose}: {path} is not a shiftnorm training checkpoint")
    for key, state in ckpt["callbacks"].items():
        if key.startswith("FrameCheckpointer"):
            return {"run_id": state["run_id"], "frames": state["frames"], "config": state["config"]}
    raise ValueError(f"{purpose}: {path} has no checkpointer state (not written by shiftnorm-train)")


def rng_state() -> dict[str, Any]:
    state = {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def all_finite(module: torch.nn.Module) -> bool:
    return all(bool(torch.isfinite(t).all()) for t in module.state_dict().values() if t.is_floating_point())


class FrameCheckpointer(L.Callback):
    """Checkpoint at the first episode boundary at or after every ``every_frames``, and on stop."""

    def __init__(
        self,
        run_dir: Path,
        stream: OnlineStream,
        every_frames: int,
        keep_last: int,
        run_id: str,
        stop: threading.Event,
        config: dict[str, Any],
    ) -> None:
        self.run_dir = Path(run_dir)
        self.stream = stream
        self.every_frames = every_frames
        self.keep_last = keep_last
        self.run_id = run_id
        self.stop = stop
        self.config = config  # the flat resolved config, to refuse resuming under another one
        self.next_frame = every_frames if every_frames > 0 else None
        self.frames = 0
        self._rng_to_restore: dict[str, Any] | None = None

    def state_dict(self) -> dict[str, Any]:
        return {
            "run_id": self.run_id,
            "next_frame": self.next_frame,
            "frames": self.frames,
            "config": self.config,
            "rng": rng_state(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.next_frame = state["next_frame"]
        self.frames = state["frames"]
        self._rng_to_restore = state["rng"]

    def on_train_batch_start(self, *args: Any) -> None:
        # Restored here, just before the stream's next env step: Lightning's setup after loading
        # the checkpoint must not shift the random streams the continuation draws from.
        if self._rng_to_restore is not None:
            set_rng_state(self._rng_to_restore)
            self._rng_to_restore = None

    def on_train_batch_end(self, trainer: L.Trainer, pl_module: L.LightningModule, *args: Any) -> None:
        if not pl_module.at_episode_boundary:
            return
        due = self.next_frame is not None and pl_module.frames >= self.next_frame
        if due or self.stop.is_set():
            self.save(trainer, pl_module)
            if due:
                while self.next_frame <= pl_module.frames:
                    self.next_frame += self.every_frames
        if self.stop.is_set():
            trainer.should_stop = True

    def save(self, trainer: L.Trainer, pl_module: L.LightningModule) -> Path:
        if not all_finite(pl_module):
            raise FloatingPointError(
                f"non-finite parameters at frame {pl_module.frames}: checkpoint not written"
            )
        self.frames = pl_module.frames
        self.stream.persist_replay()
        path = self.run_dir / f"frame-{self.frames:012d}.ckpt"
        tmp = path.with_name(path.name + ".tmp")
        trainer.save_checkpoint(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
        path.with_suffix(".replay").write_text(str(self.stream.storage.num_added))  # for pruning
        fsync_dir(self.run_dir)
        self._prune()
        return path

    def _prune(self) -> None:
        for _, old in checkpoints_in(self.run_dir)[: -self.keep_last]:
            old.unlink()
            old.with_suffix(".replay").unlink(missing_ok=True)
        kept = checkpoints_in(self.run_dir)
        marker = kept[0][1].with_suffix(".replay") if kept else None
        if marker is not None and marker.exists() and self.stream.archive is not None:
            # the oldest kept checkpoint reads the last `capacity` positions before its own count
            self.stream.archive.prune(int(marker.read_text()) - self.stream.storage.capacity)
