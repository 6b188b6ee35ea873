"""``shiftnorm-train``: validate the config, build env/replay/stream/agent, fit, track in MLflow.

Exit codes: 0 finished; 2 bad input (a config Hydra cannot compose or that fails validation, resume
checkpoint, tracking server), nothing written;
1 the run failed (exception or a non-finite loss; the MLflow run is FAILED); 128 + signal number
after SIGTERM/SIGINT or the preemption signal (shiftnorm.runtime.stop_signals: a checkpoint is written at
the next episode end, the MLflow run is KILLED; a submitit job is then requeued by submitit's own handler).
"""

from __future__ import annotations

import logging
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import hydra
import lightning as L
import torch
from hydra.errors import ConfigCompositionException, OverrideParseException
from lightning.pytorch.loggers import MLFlowLogger
from omegaconf import DictConfig, OmegaConf

from shiftnorm.agents.execution import apply_execution
from shiftnorm.agents.online import NonFiniteLossError, OnlineAgent
from shiftnorm.config.compose import CONF_DIR, composition_problem
from shiftnorm.config.keys import register as register_schema
from shiftnorm.config.validate import ConfigError, validate
from shiftnorm.data.eval_worker import EvalWorker
from shiftnorm.data.stream import OnlineStream
from shiftnorm.envs.dmc import DMCPixels, RenderEffects
from shiftnorm.replay.archive import ReplayArchive
from shiftnorm.replay.sampler import NStepSampler
from shiftnorm.replay.storage import FrameRingStorage
from shiftnorm.runtime.checkpoints import (
    FrameCheckpointer,
    StreamLoader,
    clear_status,
    load_checkpoint_meta,
    resolve_resume,
    write_status,
)
from shiftnorm.runtime.cpu_mode import apply_cpu_mode
from shiftnorm.runtime.progress import FrameProgressBar, quiet_library_output, summary_line
from shiftnorm.runtime.stop_signals import ReclaimSignals, StopOnSignal
from shiftnorm.runtime.sweep_summary import BadInput, in_multirun, run_cell
from shiftnorm.runtime.tracking import (
    check_tracking_server,
    flatten,
    log_config,
    log_environment,
    make_logger,
    resolve_tracking_uri,
)
from shiftnorm.runtime.videos import VIDEO_DIR, EvalVideos, VideoSchedule, encode_mp4, video_name

EVAL_SEED_OFFSET = 100_000  # the eval env gets its own episodes: seed + offset
# Keys a resumed run may change; every other value must equal the checkpoint's.
RESUME_MAY_CHANGE = (
    "resume",
    "run_dir",
    "mlflow",
    "trainer.accelerator",
    "checkpoint.keep_last",
    "task.num_train_frames",
    "perf",  # execution modes and where replay frames live: the same algorithm on another machine
    "video",  # what is recorded, not what is trained
)
# Keys added after checkpoints may have been written: a checkpoint without one ran with this value.
ADDED_KEY_DEFAULTS: dict[str, Any] = {
    "env.render.shadows": True,
    "env.render.reflections": True,
    "env.render.skybox": True,
    "env.render.multisampling": True,
    "agent.model.shift_units": "pixels",  # ShiftNorm before shift_units existed
}

log = logging.getLogger("shiftnorm")


def make_env(cfg: DictConfig, seed: int) -> DMCPixels:
    return DMCPixels(
        cfg.task.name,
        seed=seed,
        action_repeat=cfg.task.action_repeat,
        frame_stack=cfg.env.frame_stack,
        image_size=cfg.env.image_size,
        camera_id=cfg.task.camera_id,
        render=RenderEffects(**cfg.env.render),
    )


def accelerator_device(accelerator: str) -> torch.device:
    """The device Lightning will train on for ``trainer.accelerator`` (one device)."""
    if accelerator in ("auto", "gpu", "cuda") and torch.cuda.is_available():
        return torch.device("cuda", 0)
    if accelerator in ("auto", "mps") and torch.backends.mps.is_available():
        return torch.device("mps")
    return torch.device("cpu")


def build(
    cfg: DictConfig,
    archive: ReplayArchive | None = None,
    stop: threading.Event | None = None,
    videos: EvalVideos | None = None,
) -> tuple[OnlineAgent, OnlineStream]:
    """The agent and the stream of one run, from the composed config."""
    L.seed_everything(cfg.seed, workers=True, verbose=False)
    train_env = make_env(cfg, cfg.seed)
    eval_env = make_env(cfg, cfg.seed + EVAL_SEED_OFFSET)
    agent: OnlineAgent = hydra.utils.instantiate(
        cfg.agent.model, obs_shape=train_env.observation_shape, action_shape=train_env.action_shape
    )
    replay = cfg.agent.replay
    apply_execution(agent, cfg.perf.channels_last, cfg.perf.compile, cfg.perf.compile_mode)
    eval_worker = None
    if cfg.perf.concurrent_eval:
        with torch.random.fork_rng(devices=[]):  # its initial weights are overwritten: draw nothing for them
            twin = hydra.utils.instantiate(
                cfg.agent.model, obs_shape=train_env.observation_shape, action_shape=train_env.action_shape
            )
        eval_worker = EvalWorker(acting_snapshot(agent, twin))
    storage = FrameRingStorage(
        replay.capacity,
        (3, cfg.env.image_size, cfg.env.image_size),
        train_env.action_shape,
        frames_on=cfg.perf.replay_frames,
        device=accelerator_device(cfg.trainer.accelerator),
    )
    sampler = NStepSampler(replay.nstep, replay.discount, cfg.env.frame_stack)
    stream = OnlineStream(
        train_env,
        eval_env,
        storage,
        sampler,
        agent.act,
        batch_size=replay.batch_size,
        num_train_frames=cfg.task.num_train_frames,
        num_seed_frames=cfg.agent.loop.num_seed_frames,
        update_every_steps=cfg.agent.loop.update_every_steps,
        eval_every_frames=cfg.eval_every_frames,
        num_eval_episodes=cfg.num_eval_episodes,
        seed=cfg.seed,
        archive=archive,
        stop=stop,
        videos=videos,
        eval_worker=eval_worker,
    )
    return agent, stream


def acting_snapshot(agent: OnlineAgent, twin: OnlineAgent):
    """For concurrent evaluation: load ``twin`` (a second, uncompiled agent of the same config) with
    ``agent``'s current weights; it then acts for one evaluation while ``agent`` trains on."""

    def snapshot():
        weights = {k: v.detach().to("cpu", copy=True) for k, v in agent.state_dict().items()}
        twin.load_state_dict(weights)
        twin.to(agent.device).train(False)
        return twin.act, weights

    return snapshot


def mlflow_videos(cfg: DictConfig, run_dir: Path, logger: MLFlowLogger) -> EvalVideos | None:
    """Evaluation videos encoded under run_dir/videos and logged to the run as videos/step_<frame>.mp4."""
    if not cfg.video.enabled:
        return None

    def write(frame: int, frames: Any, fps: float) -> None:
        path = encode_mp4(frames, run_dir / VIDEO_DIR / video_name(frame), round(fps))
        logger.experiment.log_artifact(logger.run_id, str(path), artifact_path=VIDEO_DIR)

    schedule = VideoSchedule(cfg.video.enabled, cfg.video.every_evals, cfg.video.final)
    return EvalVideos(schedule, write, cfg.video.render_size)


def _flat(cfg: DictConfig) -> dict[str, Any]:
    return flatten(OmegaConf.to_container(cfg, resolve=True))


def resume_mismatches(cfg: DictConfig, saved: dict[str, Any]) -> list[str]:
    """Keys whose value differs between the config and the checkpoint's, except those allowed."""
    now = _flat(cfg)
    saved = {**{k: v for k, v in ADDED_KEY_DEFAULTS.items() if k in now}, **saved}
    keys = set(now) | set(saved)
    free = tuple(RESUME_MAY_CHANGE)
    return sorted(
        f"{k}: checkpoint {saved.get(k)!r}, now {now.get(k)!r}"
        for k in keys
        if not any(k == f or k.startswith(f + ".") for f in free) and now.get(k) != saved.get(k)
    )


@dataclass
class Outcome:
    status: str  # FINISHED, FAILED or KILLED
    run_id: str
    agent: OnlineAgent
    frames: int
    exit_code: int


def train(cfg: DictConfig, run_dir: Path, launch_dir: Path, resume_from: Path | None = None) -> Outcome:
    """Fit one run (new, or continued from ``resume_from``) and record how it ended."""
    saved = load_checkpoint_meta(resume_from) if resume_from is not None else None
    file_log = _log_to_file(run_dir)
    _resolve_cpu_mode(cfg)  # before anything reads the precision and perf.* the run records
    logger = _open_mlflow_run(cfg, run_dir, launch_dir, saved, resume_from)
    run_id = logger.run_id
    ckpt_dir = launch_dir / cfg.checkpoint.dir / run_id
    clear_status(ckpt_dir)  # absent while running, so a SIGKILL after this resume leaves none
    stop = threading.Event()
    videos = mlflow_videos(cfg, run_dir, logger)
    agent, stream = build(cfg, archive=ReplayArchive(ckpt_dir / "replay"), stop=stop, videos=videos)
    checkpointer = FrameCheckpointer(
        ckpt_dir, stream, cfg.checkpoint.every_frames, cfg.checkpoint.keep_last, run_id, stop, _flat(cfg)
    )
    signals = StopOnSignal(stop)
    bar = FrameProgressBar(cfg.task.num_train_frames, stream)
    trainer = _make_trainer(cfg, run_dir, logger, [bar, checkpointer, ReclaimSignals(signals)])
    uri = resolve_tracking_uri(cfg.mlflow.tracking_uri, launch_dir)
    log.info(
        "%s on %s, seed %d: %d frames (%d env steps at action repeat %d; no updates in the first %d), "
        "%s, precision %s; MLflow run %s in %s",
        agent.__class__.__name__,
        cfg.task.name,
        cfg.seed,
        cfg.task.num_train_frames,
        cfg.task.num_train_frames // cfg.task.action_repeat,
        cfg.task.action_repeat,
        cfg.agent.loop.num_seed_frames,
        accelerator_device(cfg.trainer.accelerator),
        cfg.trainer.precision,
        run_id,
        uri,
    )
    started, start_frames = time.perf_counter(), saved["frames"] if saved else 0
    try:
        status, exit_code, error = _fit(trainer, agent, stream, resume_from, signals, logger, ckpt_dir)
    finally:
        stream.close()
    if status == "FINISHED":
        final = ckpt_dir / "final.ckpt"
        trainer.save_checkpoint(final)
        logger.experiment.log_artifact(run_id, str(final), artifact_path="checkpoints")
    logger.experiment.set_terminated(run_id, status)
    write_status(ckpt_dir, status, "" if error is None else repr(error))
    wall_s = time.perf_counter() - started
    line = summary_line(
        status, stream.frames, cfg.task.num_train_frames, wall_s, stream.frames - start_frames, stream
    )
    log.info("%s; MLflow run %s, browse it with: mlflow ui --backend-store-uri %s", line, run_id, uri)
    logging.getLogger().removeHandler(file_log)
    file_log.close()
    signals.hand_over()  # a preempted submitit job: its handler requeues the job and exits here
    return Outcome(status, run_id, agent, stream.frames, exit_code)


def _resolve_cpu_mode(cfg: DictConfig) -> None:
    """perf.cpu_mode=auto: set the CPU's fastest mode in ``cfg`` and say which and why."""
    line = apply_cpu_mode(cfg, accelerator_device(cfg.trainer.accelerator).type)
    if line:
        log.info("%s", line)


def _log_to_file(run_dir: Path) -> logging.FileHandler:
    """This run's log lines also go to run_dir/train.log (until train() removes the handler)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    file_log = logging.FileHandler(run_dir / "train.log")
    file_log.setFormatter(logging.Formatter("[%(asctime)s][%(name)s][%(levelname)s] - %(message)s"))
    logging.getLogger().addHandler(file_log)
    return file_log


def _open_mlflow_run(
    cfg: DictConfig, run_dir: Path, launch_dir: Path, saved: dict | None, resume_from: Path | None
) -> MLFlowLogger:
    """A new MLflow run with the config logged, or the checkpoint's run set RUNNING again."""
    logger = make_logger(cfg, launch_dir, run_id=saved["run_id"] if saved else None)
    if saved:
        logger.experiment.update_run(logger.run_id, status="RUNNING")
        log.info("resuming MLflow run %s from %s (frame %d)", logger.run_id, resume_from, saved["frames"])
    else:
        log_config(logger, cfg, run_dir)
    log_environment(logger, run_dir)  # each invocation's: a resume may continue on another machine
    return logger


def _make_trainer(cfg: DictConfig, run_dir: Path, logger: MLFlowLogger, callbacks: list) -> L.Trainer:
    return L.Trainer(
        max_epochs=1,  # one epoch that the stream ends at num_train_frames
        accelerator=cfg.trainer.accelerator,
        devices=1,
        precision=cfg.trainer.precision,
        logger=logger,
        callbacks=callbacks,
        enable_checkpointing=False,
        enable_model_summary=False,
        default_root_dir=str(run_dir),
    )


def _fit(
    trainer: L.Trainer,
    agent: OnlineAgent,
    stream: OnlineStream,
    resume_from: Path | None,
    signals: StopOnSignal,
    logger: MLFlowLogger,
    ckpt_dir: Path,
) -> tuple[str, int, BaseException | None]:
    """Run the fit and map how it ended to (MLflow status, exit code, error): FINISHED; FAILED on a
    non-finite loss, an interruption or an exception (re-raised); KILLED after a stop signal."""
    run_id = logger.run_id
    status, exit_code, error = "FINISHED", 0, None
    with signals:
        try:
            # our own checkpoints hold RNG and numpy states, so they are not weights-only files
            ckpt_path = str(resume_from) if resume_from else None
            trainer.fit(agent, StreamLoader(stream), ckpt_path=ckpt_path, weights_only=False)
        except NonFiniteLossError as exc:
            status, exit_code, error = "FAILED", 1, exc
            logger.experiment.set_tag(run_id, "failed_at_frame", str(exc.frame))
            logger.experiment.set_tag(run_id, "non_finite", f"{exc.key}={exc.value}")
        except (SystemExit, KeyboardInterrupt) as exc:
            log.warning("training interrupted: %r", exc)
            if not signals.stop.is_set():
                status, exit_code, error = "FAILED", 1, exc
            # else: Lightning ends a fit after SIGTERM with SystemExit; our stop is handled below
        except Exception as exc:  # recorded in MLflow, then re-raised
            status, exit_code, error = "FAILED", 1, exc
            logger.experiment.set_tag(run_id, "error", f"{exc.__class__.__name__}: {exc}"[:5000])
            logger.experiment.set_terminated(run_id, "FAILED")
            write_status(ckpt_dir, "FAILED", repr(exc))
            raise
    if signals.stop.is_set() and status != "FAILED":
        status, exit_code = "KILLED", 128 + (signals.signum or signal.SIGTERM)
    if error is not None and status == "FAILED":
        logger.experiment.set_tag(run_id, "error", f"{error.__class__.__name__}: {error}"[:5000])
    return status, exit_code, error


def _fail(message: str) -> None:
    print(f"shiftnorm-train: {message}", file=sys.stderr)
    raise BadInput(message)


def run(cfg: DictConfig, launch_dir: Path) -> Outcome:
    """Check everything that can be checked before writing anything, then train."""
    try:
        validate(cfg)
    except ConfigError as exc:
        for line in exc.errors:
            print(f"shiftnorm-train: invalid config: {line}", file=sys.stderr)
        raise BadInput("invalid config: " + "; ".join(exc.errors)) from None
    # the precision a checkpoint is compared with is the one this run would take (train() logs why)
    apply_cpu_mode(cfg, accelerator_device(cfg.trainer.accelerator).type)
    try:
        resume_from = resolve_resume(cfg.resume, launch_dir / cfg.checkpoint.dir)
        if resume_from is not None:
            mismatches = resume_mismatches(cfg, load_checkpoint_meta(resume_from)["config"])
            if mismatches:
                _fail(f"resume: {resume_from} was trained with another config: " + "; ".join(mismatches))
    except (FileNotFoundError, ValueError) as exc:
        _fail(str(exc))
    problem = check_tracking_server(resolve_tracking_uri(cfg.mlflow.tracking_uri, launch_dir))
    if problem:
        _fail(problem)
    return train(cfg, launch_dir / cfg.run_dir, launch_dir, resume_from)


register_schema()  # conf/config.yaml's first default, read when Hydra composes


@hydra.main(config_path=str(CONF_DIR), config_name="config", version_base="1.3")
def train_from_hydra(cfg: DictConfig) -> dict[str, Any] | None:
    quiet_library_output()
    torch.set_float32_matmul_precision("high")
    if in_multirun():  # the sweep goes on past a failing cell: runtime/sweep_summary.py
        return run_cell(lambda: run(cfg, Path.cwd()))
    outcome = run(cfg, Path.cwd())
    if outcome.exit_code:
        sys.exit(outcome.exit_code)
    return None


def main() -> None:
    """``shiftnorm-train``: Hydra composes (its own message for an unknown agent/task name or a
    malformed override), then ``run``. A config Hydra cannot compose is bad input: exit 2, as
    ``run``'s validation, not Hydra's 1; nothing has been written then."""
    try:
        train_from_hydra()
    except SystemExit as exc:
        # Hydra reports the error, then exits 1 from inside its handler: the error is the context
        if exc.code == 1 and isinstance(
            exc.__context__, (ConfigCompositionException, OverrideParseException)
        ):
            _fail(composition_problem(str(exc.__context__)))
        raise


if __name__ == "__main__":
    # `python -m shiftnorm.train`: run the importable module's main, not this __main__ copy, so that a
    # launcher that pickles the task function (submitit) pickles a reference, not this module's globals
    from shiftnorm.train import main as importable_main

    importable_main()
