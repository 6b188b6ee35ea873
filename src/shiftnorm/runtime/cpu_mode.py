"""``perf.cpu_mode``: the execution mode of a run on a CPU, chosen from what the CPU can do.

``manual`` (the default) runs ``trainer.precision``, ``perf.channels_last`` and ``perf.compile`` as
set. ``auto`` sets those three, on a CPU only, to the mode measured fastest on that kind of CPU
(seconds per update against fp32 eager, DrQ-v2 / ShiftNorm; docs/benchmarks.md):

- Intel with AMX (``amx_bf16``, batch 256): bf16 + channels-last + compile 0.31x / 0.33x,
  bf16 + channels-last 0.42x / 0.68x.
- AMD EPYC with AVX-512 BF16 and no AMX (2026-12-21, batch 64, median of 7;
  docs/bench/2026-12-21-updates-epyc-avx512bf16.json): bf16 + channels-last + compile 0.67x / 0.50x,
  bf16 + channels-last 0.69x / 0.66x, bf16 0.64x / 0.67x, fp32 compile 1.02x / 0.91x.
- AMD EPYC with AVX2 only (2026-12-17, batch 256): bf16 did not finish 20 updates in 22 minutes
  (reference GEMM, no native bf16 kernels), compile 0.94x / 1.05x: fp32 eager.

So native bf16 (either flag) takes bf16 + channels-last + compile (its compile costs ~40 s once per
run), and a CPU without it fp32 eager.

The same algorithm in every mode (tests/test_fast_modes.py bounds each mode's losses and gradients
against fp32); bf16 is an approximation of the fp32 update, so a run records the mode it took: the
resolved keys are what MLflow's params and the checkpoint's config hold, next to ``perf.cpu_mode``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from omegaconf import DictConfig

from shiftnorm.runtime.environment import cpu_description

CPU_MODES = ("manual", "auto")


@dataclass(frozen=True)
class CpuExecution:
    precision: str  # trainer.precision
    channels_last: bool  # perf.channels_last
    compile: bool  # perf.compile
    why: str  # the CPU feature it follows

    @property
    def mode(self) -> str:
        """The bench's name of this mode (``shiftnorm.bench.modes``): ``bf16+channels_last``, ``fp32``."""
        tokens = ["bf16"] if self.precision == "bf16-mixed" else []
        tokens += ["channels_last"] * self.channels_last + ["compile"] * self.compile
        return "+".join(tokens) or "fp32"


def choose_cpu_execution(cpu_flags: Iterable[str]) -> CpuExecution:
    """The mode ``perf.cpu_mode=auto`` takes on a CPU with these /proc/cpuinfo flags (module docstring)."""
    flags = set(cpu_flags)
    native = [f for f in ("amx_bf16", "avx512_bf16") if f in flags]
    if native:
        return CpuExecution("bf16-mixed", True, True, f"native bf16 ({native[0]})")
    return CpuExecution("32-true", False, False, "no amx_bf16, no avx512_bf16: bf16 would be emulated")


def this_cpu_flags() -> list[str]:
    """The CPU's flags among those ``choose_cpu_execution`` reads (empty where /proc/cpuinfo is absent)."""
    flags = cpu_description()["cpu_flags"]
    return [] if flags == "none" else flags.split(",")


def apply_cpu_mode(cfg: DictConfig, device_type: str, cpu_flags: Iterable[str] | None = None) -> str | None:
    """Resolve ``perf.cpu_mode=auto`` in ``cfg`` (in place) for a run on ``device_type``; a line saying
    what it chose and why, or None for ``manual``. Off a CPU, ``auto`` changes nothing (the line says so)."""
    if cfg.perf.cpu_mode != "auto":
        return None
    if device_type != "cpu":
        return f"perf.cpu_mode=auto: training on {device_type}, not a CPU: trainer.precision, perf.* as set"
    chosen = choose_cpu_execution(this_cpu_flags() if cpu_flags is None else cpu_flags)
    cfg.trainer.precision = chosen.precision
    cfg.perf.channels_last = chosen.channels_last
    cfg.perf.compile = chosen.compile
    return f"perf.cpu_mode=auto: {chosen.mode} ({chosen.why})"
