"""Does a run fit the memory where it will run? Checked before anything is written.

The replay's frames (capacity, or the whole budget if smaller) and one update's batch are the two
sizes a user sets that can exceed a machine: the frames grow with ``agent.replay.capacity``, the
batch with ``agent.replay.batch_size``. Either, too large, would otherwise fail only after the env,
the replay and the MLflow run exist (the batch at the first update, out of memory).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from shiftnorm.paper import DMC_EPISODE_FRAMES

GIB = 2**30
FLOAT_BYTES = 4  # an update's activations are float32 at least (bf16 autocast keeps fp32 copies)
# DrQ-v2's encoder (nets/encoder.py): 4 convs 3x3 of 32 channels, stride 2 then 1, no padding
ENCODER_CHANNELS, ENCODER_LAYERS = 32, 4


def is_int(value: Any) -> bool:
    """An integer config value (true/false is not one here); validate.py uses it too."""
    return isinstance(value, int) and not isinstance(value, bool)


def encoder_activation_floats(image_size: int) -> int:
    """Floats per sample in the encoder's conv outputs, which its backward keeps."""
    side, total = (image_size - 3) // 2 + 1, 0
    for _ in range(ENCODER_LAYERS):
        total += ENCODER_CHANNELS * side * side
        side -= 2
    return total


def batch_bytes_per_sample(image_size: int, frame_stack: int) -> int:
    """A lower bound on the memory one sample of an update's batch takes at once: obs and next_obs as
    bytes (the sampled batch) and as floats (normalized and shifted), and one encoder pass's conv
    outputs kept for the critic's backward. The real peak is higher (the target's pass, the actor's)."""
    pixels = 3 * frame_stack * image_size * image_size
    return 2 * pixels + 2 * pixels * FLOAT_BYTES + encoder_activation_floats(image_size) * FLOAT_BYTES


def available_memory(frames_on: str, accelerator: str) -> tuple[int, str] | None:
    """Bytes free where the replay's frames will live, and a name for that place (None: unknown)."""
    if frames_on == "device" and accelerator in ("auto", "gpu", "cuda"):
        import torch

        if torch.cuda.is_available():
            return torch.cuda.mem_get_info()[0], "the GPU"
    free = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                free = int(line.split()[1]) * 1024
    except OSError:
        return None
    try:  # a cgroup v2 limit (SLURM --mem, docker --memory) is what the job may really use
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if limit != "max":
            used = int(Path("/sys/fs/cgroup/memory.current").read_text())
            free = min(free, int(limit) - used) if free is not None else int(limit) - used
    except (OSError, ValueError):
        pass
    return (free, "this machine") if free is not None else None


def check_replay_memory(cfg: dict[str, Any], repeat: int, errors: list[str]) -> None:
    """The frames the run will store (capacity, or the whole budget if smaller) must fit in memory."""
    capacity, size = cfg["agent"]["replay"].get("capacity"), cfg["env"].get("image_size")
    budget = cfg["task"].get("num_train_frames")
    if not all(is_int(v) for v in (capacity, size, budget)) or capacity <= 0:
        return
    steps = budget // repeat
    stored = min(capacity, steps + math.ceil(steps / max(DMC_EPISODE_FRAMES // repeat, 1)))  # + resets
    frame_bytes = 3 * size * size
    perf, trainer = cfg.get("perf", {}), cfg.get("trainer", {})
    free = available_memory(str(perf.get("replay_frames")), str(trainer.get("accelerator")))
    if free is None or stored * frame_bytes <= free[0]:
        return
    gib = GIB
    errors.append(
        f"agent.replay.capacity={capacity}: the replay's frames would take {stored * frame_bytes / gib:.1f} "
        f"GiB ({stored} steps x 3x{size}x{size} bytes) but {free[1]} has {free[0] / gib:.1f} GiB free; "
        f"allowed: at most {free[0] // frame_bytes} steps at env.image_size={size}"
    )


def check_batch_memory(cfg: dict[str, Any], errors: list[str]) -> None:
    """One update's batch must fit where the update runs (the GPU, else this machine)."""
    batch, env = cfg["agent"]["replay"].get("batch_size"), cfg["env"]
    size, stack = env.get("image_size"), env.get("frame_stack")
    if not (is_int(batch) and is_int(size) and is_int(stack)) or batch <= 0 or size < 16 or stack <= 0:
        return
    free = available_memory("device", str(cfg.get("trainer", {}).get("accelerator")))
    per_sample = batch_bytes_per_sample(size, stack)
    if free is None or batch * per_sample <= free[0]:
        return
    errors.append(
        f"agent.replay.batch_size={batch}: one update would need at least {batch * per_sample / GIB:.1f} GiB "
        f"({per_sample / 2**20:.2f} MiB a sample: obs and next_obs as bytes and floats, the encoder's "
        f"activations) but {free[1]} has {free[0] / GIB:.1f} GiB free; allowed: at most "
        f"{free[0] // per_sample} at env.image_size={size}"
    )
