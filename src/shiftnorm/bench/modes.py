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


def cpu_mode_summary(updates: dict | None, cpu_flags: list[str] | None = None) -> dict:
    """What ``perf.cpu_mode=auto`` takes on this CPU, and its measured gain where the update section
    timed both it and fp32 eager: each agent's seconds per update in that mode over fp32's."""
    from shiftnorm.runtime.cpu_mode import choose_cpu_execution, this_cpu_flags

    flags = this_cpu_flags() if cpu_flags is None else cpu_flags
    chosen = choose_cpu_execution(flags)
    rows = [r for r in (updates or {}).get("rows", []) if r.get("status") == "ok"]
    seconds = {(r["agent"], r["mode"]): r["seconds_per_update"] for r in rows}
    agents = list(dict.fromkeys(r["agent"] for r in rows))
    gain = {
        a: round(seconds[(a, chosen.mode)] / seconds[(a, "fp32")], 3)
        for a in agents
        if (a, chosen.mode) in seconds and (a, "fp32") in seconds and seconds[(a, "fp32")] > 0
    }
    return {"cpu_flags": flags, "mode": chosen.mode, "why": chosen.why, "x_fp32": gain}
