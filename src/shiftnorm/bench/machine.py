"""Facts about the machine that a figure depends on, recorded with every result."""

from __future__ import annotations

import os
import platform
from typing import Any

import lightning as L
import torch

import shiftnorm


def machine() -> dict[str, Any]:
    """CPU, cores, threads, library versions and the environment variables that change the figures."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    info: dict[str, Any] = {
        "cpu": cpu,
        "cpu_cores": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "lightning": L.__version__,
        "python": platform.python_version(),
        "MUJOCO_GL": os.environ.get("MUJOCO_GL"),
        # how idle OpenMP threads wait: PASSIVE stops them spinning on cores other processes need
        "OMP_WAIT_POLICY": os.environ.get("OMP_WAIT_POLICY"),
        "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS"),
        "malloc": shiftnorm.MALLOC,  # freed tensors kept in the heap or not (shiftnorm.runtime.memory)
        "device": torch.cuda.get_device_name(0) if torch.cuda.is_available() else "cpu",
    }
    try:
        import mujoco

        info["mujoco"] = mujoco.__version__
    except ImportError:
        pass
    return info


def gl_renderer() -> str | None:
    """The OpenGL renderer MuJoCo draws with (e.g. llvmpipe on Mesa's CPU EGL, or the NVIDIA GPU)."""
    try:
        from dm_control import suite
        from OpenGL import GL

        physics = suite.load("cartpole", "swingup").physics
        physics.render(8, 8)
        with physics.contexts.gl.make_current() as ctx:
            return ctx.call(lambda: GL.glGetString(GL.GL_RENDERER).decode())
    except Exception as exc:  # informational only
        return f"unknown ({exc.__class__.__name__})"
