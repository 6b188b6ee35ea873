"""``shiftnorm-bench``: what a run costs on this machine, each figure next to its baseline as a ratio.

Sections (each figure's baseline is measured in the same run):
- env: physics-only frames/s, and per render setting the render time and env frames/s with
  rendering (baseline: dm_control's full effects, the paper's pixels);
- replay: add time, sample time at the batch size and bytes per transition for each place the
  frames can live (baseline: host numpy);
- updates: seconds per update at the batch size for each agent under each execution mode
  (baseline: fp32 eager). Modes are ``+``-joined tokens: bf16 (autocast), channels_last, compile,
  cudagraphs (torch.compile mode reduce-overhead; CUDA only), replay_device, replay_pinned. The
  modes of one agent run round-robin, one update each per round, so a change in machine load
  hits all of them alike; a mode that fails is reported with its error and the rest go on;
- e2e: env frames/s of a short real training run (the stream, env stepping, acting, replay,
  updates through Lightning; no evaluation episodes), per agent and mode (baseline: fp32 eager);
- projection (labelled as such, not a measurement): the paper grid's hours from the e2e figures.

Usage: shiftnorm-bench [--agents drqv2,shiftnorm] [--modes fp32,bf16,...] [--updates 3]
                       [--e2e-modes fp32,bf16+channels_last+compile] [--json runs/bench.json]
docs/benchmarks.md has the figures measured so far and what they mean.
"""

from __future__ import annotations

import argparse
import datetime
import json
import logging
import os
import platform
import sys
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import hydra
import lightning as L
import numpy as np
import torch
from omegaconf import DictConfig
from torch.utils.data import DataLoader, IterableDataset

from shiftnorm.agents.execution import apply_execution
from shiftnorm.agents.online import OnlineAgent
from shiftnorm.data.batch import Batch
from shiftnorm.envs.dmc import DMCPixels, RenderEffects
from shiftnorm.replay.sampler import NStepSampler
from shiftnorm.replay.storage import FrameRingStorage

# Render settings, cheapest last; "full" (all effects, dm_control's pixels) is the baseline.
RENDER_SETTINGS: dict[str, RenderEffects] = {
    "full": RenderEffects(),
    "no_shadows": RenderEffects(shadows=False),
    "no_shadows_reflections": RenderEffects(shadows=False, reflections=False),
    "no_shadows_reflections_msaa": RenderEffects(shadows=False, reflections=False, multisampling=False),
    "none": RenderEffects(shadows=False, reflections=False, skybox=False, multisampling=False),
}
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
CPU_UPDATE_MODES = "fp32,bf16,channels_last,bf16+channels_last,compile,bf16+channels_last+compile"
GPU_UPDATE_MODES = CPU_UPDATE_MODES + ",cudagraphs,bf16+channels_last+cudagraphs"
CPU_E2E_MODES = "fp32,bf16+channels_last+compile"
GPU_E2E_MODES = "fp32,bf16+channels_last+cudagraphs+replay_device"

log = logging.getLogger("shiftnorm.bench")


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


def compose_run_config(overrides: list[str]) -> DictConfig:
    from hydra import compose, initialize_config_dir

    from shiftnorm.train import CONF_DIR

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides)


def with_ratios(
    rows: list[dict[str, Any]], key: str, baseline: float | None, ratio_key: str = "ratio"
) -> None:
    """row[ratio_key] = row[key] / baseline wherever both exist (None otherwise)."""
    for row in rows:
        value = row.get(key)
        row[ratio_key] = value / baseline if value is not None and baseline else None


def _sync() -> None:
    if torch.cuda.is_available():
        torch.cuda.synchronize()


# --------------------------------------------------------------------------- env
def bench_env(task: str, steps: int, seed: int = 0) -> dict[str, Any]:
    """Physics-only frames/s, and per render setting the render time and env frames/s with rendering."""
    cfg = compose_run_config([f"task={task}"])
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


def gl_renderer() -> str | None:
    """The OpenGL renderer MuJoCo draws with (e.g. llvmpipe on Mesa's CPU EGL, or the NVIDIA GPU)."""
    try:
        from dm_control import suite
        from OpenGL import GL

        physics = suite.load("cartpole", "swingup").physics
        physics.render(8, 8)
        with physics.contexts.gl.make_current() as ctx:
            return ctx.call(lambda: GL.glGetString(GL.GL_RENDERER).decode())
    except Exception as exc:  # noqa: BLE001 - informational only
        return f"unknown ({exc.__class__.__name__})"


# --------------------------------------------------------------------------- replay
@dataclass
class RecordedSteps:
    """Real env time steps (frame, action, reward, discount, first), replayed into any storage."""

    frame_shape: tuple[int, ...]
    action_shape: tuple[int, ...]
    steps: list[tuple[np.ndarray, np.ndarray, float, float, bool]] = field(default_factory=list)

    def fill(self, storage: FrameRingStorage, n: int) -> float:
        """Add ``n`` steps (cycling through the recording); returns seconds per add."""
        start = time.perf_counter()
        for i in range(n):
            frame, action, reward, discount, first = self.steps[i % len(self.steps)]
            storage.add(frame, action, reward, discount, first or storage.num_added == 0)
        _sync()
        return (time.perf_counter() - start) / n


def record_steps(task: str, steps: int, seed: int = 0) -> RecordedSteps:
    cfg = compose_run_config([f"task={task}"])
    env = DMCPixels(
        task, seed=seed, action_repeat=cfg.task.action_repeat, image_size=cfg.env.image_size,
        camera_id=cfg.task.camera_id,
    )  # fmt: skip
    rng = np.random.default_rng(seed)
    rec = RecordedSteps((3, env.image_size, env.image_size), env.action_shape)
    ts = env.reset()
    rec.steps.append((ts.frame, ts.action, ts.reward, ts.discount, True))
    while len(rec.steps) < steps:
        ts = env.step(rng.uniform(-1, 1, env.action_shape).astype(np.float32))
        rec.steps.append((ts.frame, ts.action, ts.reward, ts.discount, False))
        if ts.last:
            ts = env.reset()
            rec.steps.append((ts.frame, ts.action, ts.reward, ts.discount, True))
    return rec


def bench_replay(rec: RecordedSteps, batch_size: int, capacity: int, samples: int) -> dict[str, Any]:
    """Add and sample times and bytes per transition for each frame location."""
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
        _sync()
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


# --------------------------------------------------------------------------- updates
class _FixedBatches(IterableDataset):
    def __init__(self, batches: list[Batch]) -> None:
        super().__init__()
        self.batches = batches

    def __iter__(self) -> Iterator[Batch]:
        yield from self.batches


class _UpdateTimer(L.Callback):
    """Wall time of each training_step that updated (the one that meets the end of the data doesn't)."""

    def __init__(self) -> None:
        self.times: list[float] = []

    def on_train_batch_start(self, trainer: L.Trainer, *args: Any) -> None:
        _sync()
        self.start, self.step = time.perf_counter(), trainer.global_step

    def on_train_batch_end(self, trainer: L.Trainer, *args: Any) -> None:
        _sync()
        if trainer.global_step > self.step:
            self.times.append(time.perf_counter() - self.start)


def _trainer(precision: str, callbacks: list[L.Callback]) -> L.Trainer:
    return L.Trainer(
        max_epochs=1,
        accelerator="auto",
        devices=1,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        precision=precision,
        callbacks=callbacks,
    )


@dataclass
class _ModeRun:
    agent_name: str
    mode: str
    cfg: DictConfig
    agent: OnlineAgent | None = None
    status: str = "ok"
    warmup_s: float | None = None
    times: list[float] = field(default_factory=list)

    def fit(self, batches: list[Batch]) -> list[float]:
        timer = _UpdateTimer()
        _trainer(str(self.cfg.trainer.precision), [timer]).fit(
            self.agent, DataLoader(_FixedBatches(batches), batch_size=None)
        )
        return timer.times


def _make_agent(cfg: DictConfig, obs_shape: tuple[int, ...], action_shape: tuple[int, ...]) -> OnlineAgent:
    agent = hydra.utils.instantiate(cfg.agent.model, obs_shape=obs_shape, action_shape=action_shape)
    return apply_execution(agent, cfg.perf.channels_last, cfg.perf.compile, cfg.perf.compile_mode)


def _short_error(exc: BaseException) -> str:
    lines = [line for line in str(exc).splitlines() if line.strip()]
    return f"failed: {exc.__class__.__name__}: {lines[0] if lines else ''}"[:300]


def bench_updates(
    rec: RecordedSteps, agents: list[str], modes: list[str], task: str, batch_size: int, updates: int
) -> dict[str, Any]:
    """Median seconds per update per (agent, mode), modes interleaved round-robin after a warm-up."""
    storage = FrameRingStorage(len(rec.steps) + 1, rec.frame_shape, rec.action_shape)
    rec.fill(storage, len(rec.steps))
    sampler, rng = NStepSampler(3, 0.99, 3), np.random.default_rng(0)
    batches = [
        Batch.from_arrays(sampler.sample(storage, batch_size, rng), frames=10**6, env_steps=5 * 10**5)
        for _ in range(updates + 1)
    ]
    obs_shape = tuple(batches[0].obs.shape[1:])
    rows: list[dict[str, Any]] = []
    for agent_name in agents:
        runs: list[_ModeRun] = []
        for mode in modes:
            cfg = compose_run_config(
                [f"agent={agent_name}", f"task={task}", f"agent.replay.batch_size={batch_size}"]
                + mode_overrides(mode)
            )
            run = _ModeRun(agent_name, mode, cfg)
            run.status = unavailable(mode) or "ok"
            if run.status == "ok":
                try:
                    torch.manual_seed(0)
                    run.agent = _make_agent(cfg, obs_shape, rec.action_shape)
                    start = time.perf_counter()
                    run.fit(batches[:1])  # warm-up: oneDNN/cuDNN plans, torch.compile's compilation
                    run.warmup_s = time.perf_counter() - start
                except Exception as exc:  # noqa: BLE001 - reported per mode, the others go on
                    run.status, run.agent = _short_error(exc), None
            log.info("updates: %s %s warm-up %s", agent_name, mode, run.warmup_s or run.status)
            runs.append(run)
        for i in range(updates):
            for run in runs:
                if run.status != "ok":
                    continue
                try:
                    run.times += run.fit(batches[1 + i : 2 + i])
                except Exception as exc:  # noqa: BLE001
                    run.status, run.agent = _short_error(exc), None
        agent_rows = [
            {
                "agent": r.agent_name,
                "mode": r.mode,
                "status": r.status,
                "seconds_per_update": float(np.median(r.times)) if r.status == "ok" and r.times else None,
                "samples": [round(t, 6) for t in r.times],
                "warmup_s": r.warmup_s,
            }
            for r in runs
        ]
        base = next((r for r in agent_rows if r["mode"] == "fp32"), None)
        with_ratios(agent_rows, "seconds_per_update", base["seconds_per_update"] if base else None)
        rows += agent_rows
        for run in runs:
            run.agent = None  # free memory before the next agent
    return {"batch_size": batch_size, "updates": updates, "baseline": "fp32", "rows": rows}


# --------------------------------------------------------------------------- end to end
class _FrameClock(L.Callback):
    """Env frames and wall time from the end of the first update to the end of the last."""

    def __init__(self) -> None:
        self.marks: list[tuple[float, int]] = []

    def on_train_batch_start(self, trainer: L.Trainer, *args: Any) -> None:
        self.step = trainer.global_step

    def on_train_batch_end(self, trainer: L.Trainer, pl_module: OnlineAgent, *args: Any) -> None:
        _sync()
        if trainer.global_step > self.step:  # an update ran (not the step that met the frame budget)
            self.marks.append((time.perf_counter(), pl_module.frames))


def bench_e2e(
    agents: list[str],
    modes: list[str],
    task: str,
    batch_size: int | None,
    updates: int,
    seed_frames: int,
    capacity: int,
) -> dict[str, Any]:
    """Env frames/s of a short real run per (agent, mode), measured over its updates after the first."""
    from shiftnorm.train import build

    rows: list[dict[str, Any]] = []
    for agent_name in agents:
        agent_rows: list[dict[str, Any]] = []
        for mode in modes:
            row: dict[str, Any] = {"agent": agent_name, "mode": mode, "status": unavailable(mode) or "ok"}
            agent_rows.append(row)
            if row["status"] != "ok":
                continue
            try:
                batch = [f"agent.replay.batch_size={batch_size}"] if batch_size else []  # else the agent's
                cfg = compose_run_config(
                    [f"agent={agent_name}", f"task={task}", *batch, *mode_overrides(mode)]
                )
                row["batch_size"] = cfg.agent.replay.batch_size
                repeat = cfg.task.action_repeat
                per_update = cfg.agent.loop.update_every_steps * repeat
                seed_frames = max(seed_frames // repeat, 1) * repeat
                cfg.agent.loop.num_seed_frames = seed_frames
                cfg.task.num_train_frames = seed_frames + (updates + 1) * per_update
                cfg.agent.replay.capacity = capacity
                cfg.eval_every_frames = 0  # the paper also evaluates; see docs/benchmarks.md
                agent, stream = build(cfg)
                clock = _FrameClock()
                _trainer(str(cfg.trainer.precision), [clock]).fit(agent, DataLoader(stream, batch_size=None))
                (t0, f0), (t1, f1) = clock.marks[0], clock.marks[-1]
                row |= {"frames_per_s": (f1 - f0) / (t1 - t0), "frames": f1 - f0, "seconds": t1 - t0}
            except Exception as exc:  # noqa: BLE001
                row["status"] = _short_error(exc)
            log.info("e2e: %s %s %s", agent_name, mode, row.get("frames_per_s", row["status"]))
        base = next((r for r in agent_rows if r["mode"] == "fp32"), None)
        with_ratios(agent_rows, "frames_per_s", base.get("frames_per_s") if base else None)
        rows += agent_rows
    return {
        "task": task,
        "batch_size": batch_size or "each agent's own",
        "updates": updates,
        "seed_frames": seed_frames,
        "evaluation": "none",
        "rows": rows,
    }


# --------------------------------------------------------------------------- projection
PAPER_AGENTS = ("shiftnorm", "drqv2", "sac", "ddpg")  # Table 2
PAPER_SEEDS = 5  # F.1
DMC_EPISODE_FRAMES = 1000  # every suite task's time limit, in frames


def project_grid(e2e: dict[str, Any], env: dict[str, Any] | None) -> dict[str, Any]:
    """PROJECTION, not a measurement: the paper grid's hours on this machine from the e2e figures.

    hours = frames * (1 / e2e_frames_per_s + eval_frames_per_train_frame / env_frames_per_s) / 3600,
    per agent, one run at a time. Assumes every task trains as fast as the benchmarked one (action
    repeat, rendering cost and episode length differ per task) and that acting cost is negligible
    in evaluation; these inputs are all recorded in the result.
    """
    from pathlib import Path

    from omegaconf import OmegaConf

    from shiftnorm.train import CONF_DIR

    tasks = {
        p.stem: int(OmegaConf.load(p).num_train_frames) for p in sorted(Path(CONF_DIR, "task").glob("*.yaml"))
    }
    cfg = compose_run_config([])
    frames_per_agent = PAPER_SEEDS * sum(tasks.values())
    eval_fraction = cfg.num_eval_episodes * DMC_EPISODE_FRAMES / cfg.eval_every_frames
    env_fps = env["rows"][0]["env_frames_per_s"] if env else None  # full effects: the paper's pixels
    rows = []
    for r in e2e["rows"]:
        if r["status"] != "ok" or r["agent"] not in PAPER_AGENTS:
            continue
        train_h = frames_per_agent / r["frames_per_s"] / 3600
        eval_h = eval_fraction * frames_per_agent / env_fps / 3600 if env_fps else None
        rows.append(
            {
                "agent": r["agent"],
                "mode": r["mode"],
                "train_hours": train_h,
                "eval_hours": eval_h,
                "total_hours": train_h + (eval_h or 0.0),
            }
        )
    return {
        "kind": "PROJECTION from the measured figures above, not a measurement",
        "frames_per_agent": frames_per_agent,
        "tasks": tasks,
        "seeds": PAPER_SEEDS,
        "eval_frames_per_train_frame": eval_fraction,
        "env_frames_per_s_used_for_eval": env_fps,
        "rows": rows,
        "agents_not_measured": [a for a in PAPER_AGENTS if a not in {r["agent"] for r in rows}],
    }


# --------------------------------------------------------------------------- report
def machine() -> dict[str, Any]:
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
        "device": torch.cuda.get_device_name(0) if torch.cuda.is_available() else "cpu",
    }
    try:
        import mujoco

        info["mujoco"] = mujoco.__version__
    except ImportError:
        pass
    return info


def _fmt(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def print_report(result: dict[str, Any]) -> None:
    m = result["machine"]
    print(f"{result['date']}  {m['cpu']}, {m['cpu_cores']} cores, torch {m['torch']}, device {m['device']}")
    print(
        f"load average before {result['load_before']}, after {result['load_after']}; torch threads "
        f"{m['torch_threads']}, OMP_WAIT_POLICY={m['OMP_WAIT_POLICY']}, MUJOCO_GL={m['MUJOCO_GL']}"
    )
    if "env" in result:
        env = result["env"]
        print(
            f"\nenv {env['task']}: physics only {env['physics_frames_per_s']:.0f} frames/s; "
            f"renderer {env['renderer']}"
        )
        print(
            f"{'render setting':<30}{'render ms':>10}{'x full':>8}{'env frames/s':>14}{'x full':>8}"
            f"{'pixel diff':>12}"
        )
        for r in env["rows"]:
            print(
                f"{r['setting']:<30}{r['render_ms']:>10.2f}{r['render_ms_ratio']:>8.2f}"
                f"{r['env_frames_per_s']:>14.1f}{r['ratio']:>8.2f}{r['mean_abs_pixel_diff_vs_full']:>12.2f}"
            )
    if "replay" in result:
        rep = result["replay"]
        print(
            f"\nreplay (batch {rep['batch_size']}, capacity {rep['capacity']}, batches to {rep['to_device']})"
        )
        print(
            f"{'frames on':<12}{'add us':>10}{'x host':>8}{'sample ms':>11}{'x host':>8}"
            f"{'bytes/transition':>18}"
        )
        for r in rep["rows"]:
            if r["status"] != "ok":
                print(f"{r['frames_on']:<12}{r['status']}")
                continue
            print(
                f"{r['frames_on']:<12}{r['add_us']:>10.1f}{r['add_ratio']:>8.2f}{r['sample_ms']:>11.2f}"
                f"{r['sample_ratio']:>8.2f}{r['bytes_per_transition']:>18d}"
            )
    if "updates" in result:
        up = result["updates"]
        print(
            f"\nseconds per update at batch {up['batch_size']} (median of {up['updates']}; "
            "ratio to fp32 eager)"
        )
        print(f"{'agent':<12}{'mode':<40}{'s/update':>10}{'x fp32':>8}{'warm-up s':>11}")
        for r in up["rows"]:
            if r["status"] != "ok":
                print(f"{r['agent']:<12}{r['mode']:<40}{r['status']}")
                continue
            print(
                f"{r['agent']:<12}{r['mode']:<40}{r['seconds_per_update']:>10.4f}{_fmt(r['ratio'], '>8.2f')}"
                f"{_fmt(r['warmup_s'], '>11.1f')}"
            )
    if "e2e" in result:
        e2e = result["e2e"]
        print(
            f"\nend to end, {e2e['task']}, batch {e2e['batch_size']}, {e2e['updates']} updates, no evaluation"
        )
        print(f"{'agent':<12}{'mode':<40}{'batch':>6}{'frames/s':>10}{'x fp32':>8}")
        for r in e2e["rows"]:
            if r["status"] != "ok":
                print(f"{r['agent']:<12}{r['mode']:<40}{r['status']}")
                continue
            print(
                f"{r['agent']:<12}{r['mode']:<40}{r['batch_size']:>6}{r['frames_per_s']:>10.2f}"
                f"{_fmt(r['ratio'], '>8.2f')}"
            )


def print_projection(proj: dict[str, Any]) -> None:
    print(
        f"\nPROJECTION (not measured): the paper grid, {proj['frames_per_agent'] / 1e6:.0f}M frames "
        f"per agent ({proj['seeds']} seeds x {len(proj['tasks'])} tasks), one run at a time on this "
        f"machine; evaluation adds {proj['eval_frames_per_train_frame']:.2f} rendered frames per "
        "training frame"
    )
    print(f"{'agent':<12}{'mode':<40}{'train h':>10}{'eval h':>10}{'total h':>10}")
    for r in proj["rows"]:
        print(
            f"{r['agent']:<12}{r['mode']:<40}{r['train_hours']:>10.0f}{_fmt(r['eval_hours'], '>10.0f')}"
            f"{r['total_hours']:>10.0f}"
        )
    if proj["agents_not_measured"]:
        print(
            f"not measured end to end: {', '.join(proj['agents_not_measured'])} (add them with --e2e-agents)"
        )


def _quiet() -> None:
    """Lightning prints several lines per fit; the bench fits hundreds of times."""
    warnings.filterwarnings("ignore", module="lightning")
    warnings.filterwarnings("ignore", message=".*dataloader_iter.*")
    for name in ("lightning.pytorch", "lightning.fabric", "lightning"):
        logging.getLogger(name).setLevel(logging.ERROR)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    cuda = torch.cuda.is_available()
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--agents", default="drqv2,shiftnorm", help="comma-separated agent configs")
    p.add_argument("--modes", default=GPU_UPDATE_MODES if cuda else CPU_UPDATE_MODES, help="update modes")
    p.add_argument("--task", default="cartpole_swingup")
    p.add_argument("--batch-size", type=int, default=256)
    p.add_argument(
        "--updates",
        type=int,
        default=20 if cuda else 3,
        help="timed updates per agent and mode (after a warm-up)",
    )
    p.add_argument("--env-steps", type=int, default=60, help="env steps timed per render setting")
    p.add_argument("--replay-steps", type=int, default=300, help="real env steps recorded for the replay")
    p.add_argument("--replay-capacity", type=int, default=5000, help="transitions added per frame location")
    p.add_argument("--e2e-modes", default=GPU_E2E_MODES if cuda else CPU_E2E_MODES)
    p.add_argument("--e2e-agents", default=None, help="default: --agents")
    # a GPU update takes milliseconds: more of them for a stable figure, as cheaply
    p.add_argument(
        "--e2e-updates", type=int, default=500 if cuda else 3, help="updates of each end-to-end run"
    )
    p.add_argument("--e2e-batch-size", type=int, default=None, help="default: each agent's (paper) batch")
    p.add_argument(
        "--e2e-seed-frames", type=int, default=400, help="frames collected before the first update"
    )
    p.add_argument("--e2e-capacity", type=int, default=100_000)
    p.add_argument("--skip", default="", help="comma-separated sections to skip: env,replay,updates,e2e")
    p.add_argument("--json", default="runs/bench.json", help="where to write the results ('' to skip)")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's choice)")
    return p.parse_args(argv)


def run(args: argparse.Namespace) -> dict[str, Any]:
    skip = {s for s in args.skip.split(",") if s}
    agents = [a for a in args.agents.split(",") if a]
    modes = [m for m in args.modes.split(",") if m]
    e2e_modes = [m for m in args.e2e_modes.split(",") if m]
    for mode in modes + e2e_modes:
        mode_overrides(mode)  # fail on a typo before measuring anything
    result: dict[str, Any] = {
        "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "command": " ".join(["shiftnorm-bench", *sys.argv[1:]]),
        "args": vars(args),
        "machine": machine(),
        "load_before": [round(x, 2) for x in os.getloadavg()],
    }
    if "env" not in skip:
        log.info("env: physics and %d render settings", len(RENDER_SETTINGS))
        result["env"] = bench_env(args.task, args.env_steps)
    rec = record_steps(args.task, args.replay_steps) if not {"replay", "updates"} <= skip else None
    if "replay" not in skip:
        log.info("replay: add and sample per frame location")
        result["replay"] = bench_replay(rec, args.batch_size, args.replay_capacity, samples=10)
    if "updates" not in skip:
        result["updates"] = bench_updates(rec, agents, modes, args.task, args.batch_size, args.updates)
    if "e2e" not in skip:
        e2e_agents = [a for a in (args.e2e_agents or args.agents).split(",") if a]
        result["e2e"] = bench_e2e(
            e2e_agents, e2e_modes, args.task, args.e2e_batch_size, args.e2e_updates, args.e2e_seed_frames,
            args.e2e_capacity,
        )  # fmt: skip
        result["projection"] = project_grid(result["e2e"], result.get("env"))
    result["load_after"] = [round(x, 2) for x in os.getloadavg()]
    return result


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    progress = logging.StreamHandler(sys.stderr)  # own handler: absl has claimed the root logger
    progress.setFormatter(logging.Formatter("[bench %(asctime)s] %(message)s", "%H:%M:%S"))
    log.addHandler(progress)
    log.setLevel(logging.INFO)
    log.propagate = False
    _quiet()
    torch.set_float32_matmul_precision("high")  # as shiftnorm-train sets it
    if args.threads:
        torch.set_num_threads(args.threads)
    result = run(args)
    print_report(result)
    if "projection" in result:
        print_projection(result["projection"])
    if args.json:
        os.makedirs(os.path.dirname(args.json) or ".", exist_ok=True)
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)
        print(f"\nwrote {args.json}")


if __name__ == "__main__":
    main()
