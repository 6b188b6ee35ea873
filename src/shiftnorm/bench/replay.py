"""Replay cost: add time, sample time and bytes per transition for each place the frames can live."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import torch

from shiftnorm.bench.measure import sync, with_ratios
from shiftnorm.bench.recording import RecordedSteps
from shiftnorm.data.batch import Batch
from shiftnorm.replay.sampler import NStepSampler
from shiftnorm.replay.storage import FrameRingStorage


def bench_replay(rec: RecordedSteps, batch_size: int, capacity: int, samples: int) -> dict[str, Any]:
    """Add and sample times and bytes per transition for each frame location (baseline: host numpy)."""
    device = torch.device("cuda") if torch.cuda.is_available() else torch.device("cpu")
    sampler = NStepSampler(3, 0.99, 3)
    rows: list[dict[str, Any]] = []
    for frames_on in ("host", "device", "pinned"):
        if frames_on == "pinned" and not torch.cuda.is_available():
            rows.append({"frames_on": frames_on, "status": "skipped: page-locked memory needs CUDA"})
            continue
        storage = FrameRingStorage(capacity, rec.frame_shape, rec.action_shape, frames_on, device)
        add_s = rec.fill(storage, capacity)
        rng = np.random.default_rng(0)
        sampler.sample(storage, batch_size, rng)  # warm-up
        start = time.perf_counter()
        for _ in range(samples):
            arrays = sampler.sample(storage, batch_size, rng)
            Batch.from_arrays(arrays, frames=0, env_steps=0).to(device)  # what the agent receives
        sync()
        rows.append(
            {
                "frames_on": frames_on,
                "device": str(storage.frames.device) if frames_on != "host" else "cpu (numpy)",
                "status": "ok",
                "add_us": 1e6 * add_s,
                "sample_ms": 1000 * (time.perf_counter() - start) / samples,
                "bytes_per_transition": storage.bytes_per_step,
            }
        )
    ok = [r for r in rows if r["status"] == "ok"]
    with_ratios(ok, "add_us", ok[0]["add_us"], "add_ratio")
    with_ratios(ok, "sample_ms", ok[0]["sample_ms"], "sample_ratio")
    return {"batch_size": batch_size, "capacity": capacity, "to_device": str(device), "rows": rows}
