"""What produced a run: library versions, the CPU, its instruction sets and the threads torch ran
on, the GPU, the code.

Rounding alone can change a run's outcome (docs/learning-check.md), so every run records the
environment of each invocation (a resumed run may continue on another machine): as MLflow tags
``env.*`` (the newest invocation's) and as an artifact ``environment/<time>.json`` per invocation, with
the uncommitted diff as ``environment/<time>.diff`` when the tree was dirty.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.metadata
import platform
import subprocess
from pathlib import Path
from typing import Any

PACKAGES = ("torch", "mujoco", "dm-control", "numpy", "lightning", "mlflow", "hydra-core")
CPU_FLAGS = ("amx_bf16", "avx512_bf16", "avx512f", "avx2")  # which fast paths the CPU has
REPO = Path(__file__).resolve().parents[3]  # a source checkout (editable install)
LOCK_FILES = ("requirements/cpu-dev.txt",)  # what `make install` installs (scripts/lock.sh)


def _version(package: str) -> str:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return "absent"


def cpu_description() -> dict[str, str]:
    """The CPU's model name and which of CPU_FLAGS it has (Linux's /proc/cpuinfo; else 'unknown')."""
    model, flags = platform.processor() or "unknown", set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name":
                model = value.strip()
            elif key.strip() == "flags":
                flags = set(value.split())
                break
    except OSError:
        pass
    return {"cpu": model, "cpu_flags": ",".join(f for f in CPU_FLAGS if f in flags) or "none"}


def torch_threads() -> str:
    """The intra-op threads torch runs on (OMP_NUM_THREADS, else one per core): a thread count
    changes the order of reductions, so a learning run's outcome can depend on it."""
    import torch

    return str(torch.get_num_threads())


def gpu_description() -> dict[str, str]:
    import torch

    if not torch.cuda.is_available():
        return {"gpu": "none"}
    props = torch.cuda.get_device_properties(0)
    driver = "unknown"
    with contextlib.suppress(OSError, subprocess.SubprocessError):
        driver = subprocess.run(
            ["nvidia-smi", "--query-gpu=driver_version", "--format=csv,noheader"],
            capture_output=True, text=True, timeout=20, check=True,
        ).stdout.split("\n")[0].strip()  # fmt: skip
    return {
        "gpu": props.name,
        "gpu_driver": driver,
        "cuda": str(torch.version.cuda),
        "cudnn": str(torch.backends.cudnn.version()),
    }


def _git(*args: str) -> str | None:
    try:
        done = subprocess.run(
            ["git", *args], cwd=REPO, capture_output=True, text=True, timeout=20, check=True
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout


def code_description() -> tuple[dict[str, str], str | None]:
    """The git commit, whether the tree is dirty, and the diff when it is (None when clean)."""
    from shiftnorm.runtime.tracking import git_commit

    status = _git("status", "--porcelain", "--untracked-files=no")
    if status is None:
        return {"git_commit": git_commit(REPO), "git_dirty": "unknown"}, None
    diff = _git("diff", "HEAD") if status.strip() else None
    return {"git_commit": git_commit(REPO), "git_dirty": str(bool(status.strip())).lower()}, diff


def lock_hash() -> str:
    """sha256 (first 16 hex digits) of the dependency lock the environment was installed from."""
    for name in LOCK_FILES:
        path = REPO / name
        if path.is_file():
            return hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    return "no lock file"


def describe() -> tuple[dict[str, Any], str | None]:
    """(everything above as flat strings, the uncommitted diff or None)."""
    code, diff = code_description()
    env: dict[str, Any] = {
        "python": platform.python_version(),
        **{package: _version(package) for package in PACKAGES},
        "lock_sha256": lock_hash(),
        **cpu_description(),
        "torch_threads": torch_threads(),
        **gpu_description(),
        **code,
    }
    return env, diff
