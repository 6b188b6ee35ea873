"""Execution modes: ``+``-joined tokens, each token a set of the config overrides shiftnorm-train reads."""

from __future__ import annotations

import torch

# Mode tokens -> config overrides (the same keys shiftnorm-train reads).
MODE_TOKENS: dict[str, list[str]] = {
    "fp32": [],
    "bf16": ["trainer.precision=bf16-mixed"],
    "channels_last": ["perf.channels_last=true"],
    "compile": ["perf.compile=true"],
    "cudagraphs": ["perf.compile=true", "perf.compile_mode=reduce-overhead"],
    "replay_device": ["perf.replay_frames=device"],
    "replay_pinned": ["perf.replay_frames=pinned"],
}
CUDA_ONLY_TOKENS = ("cudagraphs", "replay_pinned")
# The CLI's defaults: what is worth comparing on each kind of machine.
CPU_UPDATE_MODES = "fp32,bf16,channels_last,bf16+channels_last,compile,bf16+channels_last+compile"
GPU_UPDATE_MODES = CPU_UPDATE_MODES + ",cudagraphs,bf16+channels_last+cudagraphs"
CPU_E2E_MODES = "fp32,bf16+channels_last+compile"
GPU_E2E_MODES = "fp32,bf16+channels_last+cudagraphs+replay_device"


def mode_overrides(mode: str) -> list[str]:
    """Config overrides for a ``+``-joined mode; raises ValueError naming an unknown token."""
    overrides: list[str] = []
    for token in mode.split("+"):
        if token not in MODE_TOKENS:
            raise ValueError(f"unknown mode token {token!r} in {mode!r}: allowed {', '.join(MODE_TOKENS)}")
        overrides += MODE_TOKENS[token]
    return overrides


def unavailable(mode: str) -> str | None:
    """Why ``mode`` cannot run on this machine, or None."""
    if not torch.cuda.is_available():
        needs_cuda = [t for t in mode.split("+") if t in CUDA_ONLY_TOKENS]
        if needs_cuda:
            return f"skipped: {', '.join(needs_cuda)} needs CUDA"
    return None
