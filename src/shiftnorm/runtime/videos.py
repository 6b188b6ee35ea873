"""Evaluation videos: which evaluations record one, and the MP4 they are written to.

A recorded evaluation keeps the frames of its first episode: the env's own pixels (the last frame of
each observation, what the agent sees; no extra rendering) or, with ``video.render_size``, a second
render of the same physics state at that size (MuJoCo rendering reads the state and draws no random
numbers, so the episode and every RNG stream are the same either way). Frames are encoded as H.264
in MP4 (yuv420p, the one pixel format browsers decode) with PyAV, whose wheels carry FFmpeg and
libx264, and logged to MLflow as ``videos/step_<env frame>.mp4``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

VIDEO_DIR = "videos"  # the MLflow artifact folder


def video_name(frame: int) -> str:
    """``step_<env frame>.mp4``: MLflow's UI reads the number after ``step_`` as the step."""
    return f"step_{frame}.mp4"


def video_frame(name: str) -> int | None:
    """The env frame in a ``step_<frame>.mp4`` name; None for any other name."""
    if name.startswith("step_") and name.endswith(".mp4") and name[5:-4].isdigit():
        return int(name[5:-4])
    return None


def newest_video(folder: Path) -> tuple[int, Path] | None:
    """(frame, path) of the ``step_<frame>.mp4`` in ``folder`` with the largest frame, if any."""
    found = [(f, p) for p in folder.glob("step_*.mp4") if (f := video_frame(p.name)) is not None]
    return max(found) if found else None


@dataclass(frozen=True)
class VideoSchedule:
    """Record every ``every_evals``-th evaluation (0: none of them) and, with ``final``, the last."""

    enabled: bool = True
    every_evals: int = 10
    final: bool = True

    def records(self, eval_index: int, is_final: bool) -> bool:
        """``eval_index``: 0 for the evaluation at frame 0, k for the one at k * eval_every_frames."""
        if not self.enabled:
            return False
        return (self.every_evals > 0 and eval_index % self.every_evals == 0) or (self.final and is_final)


@dataclass(frozen=True)
class EvalVideos:
    """What the stream needs to record: when, at which size, and where the frames go."""

    schedule: VideoSchedule
    # (env frame of the evaluation, frames (T, H, W, 3) uint8, frames per second for real time)
    write: Callable[[int, np.ndarray, float], None]
    render_size: int | None = None  # None: the env's own pixels


def encode_mp4(frames: np.ndarray, path: Path, fps: int) -> Path:
    """Write ``frames`` (T, H, W, 3) uint8 RGB as an H.264 MP4 that browsers play.

    Odd sizes are padded by one black row/column: yuv420p needs even ones. ``+faststart`` moves the
    index to the front, so a browser can start playing before the whole file has arrived.
    """
    import av

    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
        raise ValueError(f"video frames must be uint8 (T, H, W, 3), got {frames.dtype} {frames.shape}")
    pad_h, pad_w = frames.shape[1] % 2, frames.shape[2] % 2
    if pad_h or pad_w:
        frames = np.pad(frames, ((0, 0), (0, pad_h), (0, pad_w), (0, 0)))
    path.parent.mkdir(parents=True, exist_ok=True)
    with av.open(str(path), mode="w", options={"movflags": "+faststart"}) as container:
        stream = container.add_stream("libx264", rate=fps)
        stream.height, stream.width = frames.shape[1], frames.shape[2]
        stream.pix_fmt = "yuv420p"
        stream.options = {"crf": "18", "preset": "veryfast"}  # near-lossless at these tiny sizes
        for image in frames:
            container.mux(stream.encode(av.VideoFrame.from_ndarray(image, format="rgb24")))
        container.mux(stream.encode())  # flush the encoder
    return path


def frame_strip(frames: np.ndarray, count: int = 6) -> np.ndarray:
    """``count`` frames evenly spaced from the first to the last, side by side: (H, count * W, 3)."""
    picks = np.linspace(0, len(frames) - 1, num=min(count, len(frames))).round().astype(int)
    return np.concatenate(list(frames[picks]), axis=1)


def decode_frames(path: Path) -> np.ndarray:
    """All frames of a video file as (T, H, W, 3) uint8 RGB (for tests and the report's strips)."""
    import av

    with av.open(str(path)) as container:
        return np.stack([f.to_ndarray(format="rgb24") for f in container.decode(video=0)])
