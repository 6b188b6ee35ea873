"""Env cost: physics-only frames/s, and per render setting the render time and env frames/s."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from shiftnorm.bench.machine import gl_renderer
from shiftnorm.bench.measure import with_ratios
from shiftnorm.config.compose import compose_config
from shiftnorm.envs.dmc import DMCPixels, RenderEffects

# Render settings, cheapest last; "full" (all effects, dm_control's pixels) is the baseline.
RENDER_SETTINGS: dict[str, RenderEffects] = {
    "full": RenderEffects(),
    "no_shadows": RenderEffects(shadows=False),
    "no_shadows_reflections": RenderEffects(shadows=False, reflections=False),
    "no_shadows_reflections_msaa": RenderEffects(shadows=False, reflections=False, multisampling=False),
    "none": RenderEffects(shadows=False, reflections=False, skybox=False, multisampling=False),
}


def bench_env(task: str, steps: int, seed: int = 0) -> dict[str, Any]:
    """Physics-only frames/s, and per render setting the render time and env frames/s with rendering."""
    cfg = compose_config([f"task={task}"])
    repeat, camera, size = cfg.task.action_repeat, cfg.task.camera_id, cfg.env.image_size
    rows: list[dict[str, Any]] = []
    reference: np.ndarray | None = None
    physics_fps: float | None = None
    for name, effects in RENDER_SETTINGS.items():
        env = DMCPixels(
            task, seed=seed, action_repeat=repeat, image_size=size, camera_id=camera, render=effects
        )
        rng = np.random.default_rng(seed)
        first = env.reset().frame  # the same initial state in every setting (same task seed)
        if reference is None:
            reference = first
        # DMCPixels' internals on purpose: the render alone, and dm_control's step without it
        env._render()  # warm the GL context
        start = time.perf_counter()
        for _ in range(steps):
            env._render()
        render_s = (time.perf_counter() - start) / steps
        if physics_fps is None:  # physics alone: dm_control steps without rendering
            start = time.perf_counter()
            for _ in range(steps * repeat):
                ts = env._env.step(rng.uniform(-1, 1, env.action_shape))
                if ts.last():
                    env._env.reset()
            physics_fps = steps * repeat / (time.perf_counter() - start)
            env.reset()
        start = time.perf_counter()
        for _ in range(steps):
            if env.step(rng.uniform(-1, 1, env.action_shape).astype(np.float32)).last:
                env.reset()
        rows.append(
            {
                "setting": name,
                "effects": {
                    k: getattr(effects, k) for k in ("shadows", "reflections", "skybox", "multisampling")
                },
                "render_ms": 1000 * render_s,
                "env_frames_per_s": steps * repeat / (time.perf_counter() - start),
                "mean_abs_pixel_diff_vs_full": float(
                    np.abs(first.astype(int) - reference.astype(int)).mean()
                ),
            }
        )
    with_ratios(rows, "env_frames_per_s", rows[0]["env_frames_per_s"])
    with_ratios(rows, "render_ms", rows[0]["render_ms"], "render_ms_ratio")
    return {
        "task": task,
        "steps": steps,
        "physics_frames_per_s": physics_fps,
        "renderer": gl_renderer(),
        "rows": rows,
    }
