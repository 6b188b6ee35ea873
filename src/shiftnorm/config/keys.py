"""The training config's schema: every run-level key's type, default and allowed values, in one place.

Why dataclasses: a key is one line here (its type annotation, its default, its range), so a new key
is one edit and cannot drift from a second table. Hydra reads the defaults from this module (they are
registered as the ``schema`` config that ``conf/config.yaml`` lists first); ``shiftnorm.config.validate``
checks a composed config's types and ranges against the same fields. The schema is registered as a
plain mapping, not as a Hydra structured config, so that a bad value reaches our validation (one line,
exit 2) instead of failing inside Hydra's composition with a traceback-shaped message, and so that
``1`` is not silently read as ``true``.

Values chosen by a config group (``task/``, ``agent/``) have no default here: the group's file holds
them, and this module only says what is allowed. An agent's ``model`` block is checked against the
agent class's ``__init__`` annotations, with the ranges of ``MODEL_RANGES``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import MISSING, dataclass, field
from typing import Any

from shiftnorm.agents.execution import COMPILE_MODES
from shiftnorm.aug.shift_units import SHIFT_UNITS
from shiftnorm.replay.storage import FRAME_LOCATIONS
from shiftnorm.runtime.cpu_mode import CPU_MODES


@dataclass(frozen=True)
class Allowed:
    """A range: ``check(value)`` must hold; ``text`` says what is allowed, for the error line."""

    check: Callable[[Any], bool]
    text: str


def setting(default: Any = MISSING, allowed: Allowed | None = None, *, optional: bool = False) -> Any:
    """A config key: its default (none: a config group supplies it) and its allowed values.

    ``optional``: the key may be absent from a composed config (it is then not a default either).
    """
    metadata = {"allowed": allowed, "optional": optional}
    if isinstance(default, type) and dataclasses.is_dataclass(default):
        return field(default_factory=default, metadata=metadata)
    return field(default=default, metadata=metadata)


def one_of(values: Sequence[Any], text: str | None = None) -> Allowed:
    return Allowed(lambda v: v in values, text or ", ".join(map(str, values)))


POSITIVE_INT = Allowed(lambda v: v > 0, "an integer > 0")

# A count of env (agent) steps as frames: ${steps_to_frames:STEPS,${task.action_repeat}}
STEPS_TO_FRAMES = "steps_to_frames"
EVAL_EVERY_STEPS_F1 = 20_000  # F.1: "evaluated with the same periodicity of 20000 environment steps"


# A default cadence that a shorter budget caps: ${at_most:CADENCE,${task.num_train_frames}}, so that
# shortening a run (task.num_train_frames=800) gives a valid run instead of "above the budget" errors.
# A cadence the user sets is never capped: validate.py refuses one above the budget.
AT_MOST = "at_most"
BUDGET = "${task.num_train_frames}"


def capped(cadence: int | str) -> str:
    """The interpolation of a default cadence capped at the budget (frames)."""
    return f"${{{AT_MOST}:{cadence},{BUDGET}}}"


# The agents' default seed frames in a budget too short for them:
# ${seed_frames_within:FRAMES,${task.num_train_frames},${task.action_repeat}} is FRAMES, or the
# budget's first half (whole env steps) when that is less, so that a short run still updates.
SEED_FRAMES_WITHIN = "seed_frames_within"


def seed_frames_within(frames: int | str, budget: int | str, action_repeat: int | str) -> int:
    """The seed frames a default of ``frames`` gives in a budget of ``budget`` frames."""
    half = int(budget) // 2 // int(action_repeat) * int(action_repeat)
    return min(int(frames), half)


# A run's name: ${cell_name:${agent.name},${task.name},${seed}}
CELL_NAME = "cell_name"
# Overrides that do not change what a cell trains, so not part of its name: where it logs and resumes.
NOT_IDENTITY = ("agent", "task", "seed", "run_name", "run_dir", "resume", "checkpoint.dir", "mlflow.")


def command_line_overrides() -> list[str]:
    """This run's (or this sweep cell's) command-line overrides, as Hydra recorded them."""
    from hydra.core.hydra_config import HydraConfig

    return list(HydraConfig.get().overrides.task) if HydraConfig.initialized() else []


def sweep_cell_overrides() -> list[str]:
    """In a Hydra multirun: this cell's command-line overrides that change what it trains, sorted."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    if not HydraConfig.initialized() or HydraConfig.get().mode != RunMode.MULTIRUN:
        return []
    out = []
    for item in command_line_overrides():
        key = item.split("=", 1)[0].lstrip("+~")
        if not any(key == k or (k.endswith(".") and key.startswith(k)) for k in NOT_IDENTITY):
            out.append(item)
    return sorted(out)


def cell_name(agent: str, task: str, seed: int) -> str:
    """``<agent>-<task>-s<seed>``; in a sweep whose cells also set other keys (``-m agent.model.aug_lr=
    1e-6,2e-6``), a short hash of those overrides is appended, so that no two cells share a name, a
    checkpoint folder or a log folder, and ``resume=auto`` never continues a sibling. The same command
    relaunched gives the same names, so it resumes each cell. The run's ``overrides`` tag lists them."""
    import hashlib
    import json

    name = f"{agent}-{task}-s{seed}"
    extra = sweep_cell_overrides()
    if extra:
        name += "-" + hashlib.sha1(json.dumps(extra).encode()).hexdigest()[:8]
    return name


def register_resolvers() -> None:
    """The resolvers the composed config uses (idempotent); called where configs are composed."""
    from omegaconf import OmegaConf

    if not OmegaConf.has_resolver(STEPS_TO_FRAMES):
        OmegaConf.register_new_resolver(STEPS_TO_FRAMES, lambda steps, repeat: int(steps) * int(repeat))
    if not OmegaConf.has_resolver(AT_MOST):
        OmegaConf.register_new_resolver(AT_MOST, lambda cadence, budget: min(int(cadence), int(budget)))
    if not OmegaConf.has_resolver(SEED_FRAMES_WITHIN):
        OmegaConf.register_new_resolver(SEED_FRAMES_WITHIN, seed_frames_within)
    if not OmegaConf.has_resolver(CELL_NAME):
        OmegaConf.register_new_resolver(CELL_NAME, cell_name)


NON_NEGATIVE_INT = Allowed(lambda v: v >= 0, "an integer >= 0")
POSITIVE = Allowed(lambda v: v > 0, "a number > 0")
NON_NEGATIVE = Allowed(lambda v: v >= 0, "a number >= 0")
UNIT_INTERVAL = Allowed(lambda v: 0 <= v <= 1, "a number in [0, 1]")


@dataclass(kw_only=True)  # fields with and without defaults in any order
class RenderConfig:
    # MuJoCo's rendering effects. The defaults are dm_control's (DrQ-v2's and the paper's pixels).
    # Switching any off makes rendering cheaper (shadows cost most of a frame on Mesa's llvmpipe, see
    # docs/benchmarks.md) but CHANGES THE OBSERVATIONS: such runs are not comparable with the paper.
    shadows: bool = True
    reflections: bool = True  # the mirrored floor
    skybox: bool = True
    multisampling: bool = True  # offscreen anti-aliasing (model.vis.quality.offsamples; false sets 0)


@dataclass(kw_only=True)
class EnvConfig:
    image_size: int = setting(84, Allowed(lambda v: v >= 16, "an integer >= 16"))  # Table 3
    frame_stack: int = setting(3, POSITIVE_INT)  # F.1: stacks of 3 consecutive RGB frames
    render: RenderConfig = setting(RenderConfig)


@dataclass(kw_only=True)
class CheckpointConfig:
    dir: str = "checkpoints/${run_name}"  # one subfolder per MLflow run id: checkpoints + replay segments
    # taken at the first episode end at or after each multiple; 0: only on a stop signal (and the
    # final.ckpt of a finished run)
    every_frames: int = setting(capped(100_000), NON_NEGATIVE_INT)
    keep_last: int = setting(2, POSITIVE_INT)


@dataclass(kw_only=True)
class VideoConfig:
    # One episode of an evaluation, as an MP4 artifact videos/step_<env frame>.mp4 (shiftnorm.runtime.videos).
    enabled: bool = True
    # every Nth evaluation (the one at frame 0 is the 0th); 0: none
    every_evals: int = setting(10, NON_NEGATIVE_INT)
    final: bool = True  # and the run's last evaluation
    # null: the env's own pixels (free); N: a second N x N render of each frame (costs rendering time,
    # docs/benchmarks.md), the same episode and RNG streams
    render_size: int | None = setting(None, Allowed(lambda v: v is None or v >= 16, "null or >= 16"))


@dataclass(kw_only=True)
class TrainerConfig:
    accelerator: str = setting(
        "auto", one_of(("auto", "cpu", "gpu", "cuda", "mps"), "auto, cpu, gpu, cuda or mps")
    )
    # bf16-mixed: bf16 autocast in every update (acting stays fp32)
    precision: str | int = setting(
        "32-true",
        Allowed(
            lambda v: str(v) in ("32-true", "32", "bf16-mixed", "16-mixed"), "32-true, bf16-mixed or 16-mixed"
        ),
    )


@dataclass(kw_only=True)
class PerfConfig:
    # How the same algorithm is executed (docs/benchmarks.md measures each). The defaults are fp32
    # eager, which gives today's reference numbers; a resumed run may change any of these.
    channels_last: bool = False  # conv weights and image batches in channels-last (NHWC) memory format
    compile: bool = False  # torch.compile every network in place (state_dict keys unchanged)
    # torch.compile's mode; reduce-overhead also captures CUDA graphs on a GPU (a no-op on CPU)
    compile_mode: str = setting("default", one_of(COMPILE_MODES))
    # where replay frames live: host (numpy), pinned (a torch tensor, page-locked when CUDA is
    # available, so batches are copied to the GPU asynchronously) or device (a uint8 torch tensor on
    # the accelerator: batches are gathered there). Samples are identical in every case.
    replay_frames: str = setting("host", one_of(FRAME_LOCATIONS))
    # evaluations on a thread of their own, acting with a snapshot of the weights taken at the
    # evaluation frame, while training goes on (shiftnorm.data.eval_worker); the same returns
    concurrent_eval: bool = False
    # auto: on a CPU, trainer.precision, channels_last and compile are set to the mode measured
    # fastest for the CPU's instruction set (shiftnorm.runtime.cpu_mode); manual: as set
    cpu_mode: str = setting("manual", one_of(CPU_MODES))


@dataclass(kw_only=True)
class MlflowConfig:
    tracking_uri: str | None = None  # null: $MLFLOW_TRACKING_URI, else sqlite:///<launch dir>/mlflow.db
    experiment_name: str = "shiftnorm"
    artifact_location: str | None = None  # null with the default store: <launch dir>/mlruns


@dataclass(kw_only=True)
class ReplayConfig:  # values: conf/agent/*.yaml
    capacity: int = setting(allowed=POSITIVE_INT)  # time steps (one stored frame each)
    nstep: int = setting(allowed=POSITIVE_INT)
    discount: float = setting(allowed=UNIT_INTERVAL)
    batch_size: int = setting(allowed=POSITIVE_INT)


@dataclass(kw_only=True)
class LoopConfig:  # values: conf/agent/*.yaml
    num_seed_frames: int = setting(allowed=NON_NEGATIVE_INT)  # no updates before this many env frames
    update_every_steps: int = setting(allowed=POSITIVE_INT)


@dataclass(kw_only=True)
class AgentConfig:  # values: conf/agent/*.yaml
    name: str = setting()
    replay: ReplayConfig = setting(ReplayConfig)
    loop: LoopConfig = setting(LoopConfig)
    model: dict[str, Any] = setting()  # checked against the class named by its _target_


@dataclass(kw_only=True)
class ScheduleConfig:  # a linear schedule; the duration counts env steps, as in DrQ-v2's schedule
    init: float = setting(allowed=POSITIVE)
    final: float = setting(allowed=POSITIVE)
    duration_steps: int = setting(allowed=POSITIVE_INT)


@dataclass(kw_only=True)
class TaskConfig:  # values: conf/task/*.yaml
    name: str = setting()
    action_repeat: int = setting(allowed=POSITIVE_INT)
    camera_id: int = setting(allowed=NON_NEGATIVE_INT)
    num_train_frames: int = setting(allowed=POSITIVE_INT)
    stddev_schedule: ScheduleConfig = setting(ScheduleConfig)


@dataclass(kw_only=True)
class TrainConfig:
    """What ``shiftnorm-train`` composes. Budgets and counters carry their unit: ``*_frames`` are env
    frames, ``*_steps`` are env (agent) steps, and one env step = ``task.action_repeat`` frames."""

    seed: int = setting(1, NON_NEGATIVE_INT)
    run_name: str = "${cell_name:${agent.name},${task.name},${seed}}"  # + a hash of a sweep's other overrides
    run_dir: str = "runs/${run_name}/${now:%Y%m%d-%H%M%S}"  # logs and the composed config of this invocation
    # auto: continue the newest unfinished run of this run_name from checkpoint.dir, if any;
    # never: always start a new run; or the path of a run's checkpoint folder or of one .ckpt file.
    resume: str = setting("auto", Allowed(bool, "'auto', 'never' or a checkpoint path"))
    env: EnvConfig = setting(EnvConfig)
    # Evaluation: F.1 "every 20000 environment steps". The paper's "environment steps" are agent steps
    # ("we also use environment steps to measure sample complexity ... with action repeat of 2"; Table
    # 2's "100k/500k steps", read the same way by the report), so 20000 x action_repeat frames: 40000
    # at action repeat 2, 80000 for hopper_hop's 4 (DrQ-v2 evaluates every 10000 frames).
    eval_every_frames: int = setting(  # 0: no evaluation
        capped(f"${{{STEPS_TO_FRAMES}:{EVAL_EVERY_STEPS_F1},${{task.action_repeat}}}}"), NON_NEGATIVE_INT
    )
    num_eval_episodes: int = setting(10, POSITIVE_INT)  # F.1
    video: VideoConfig = setting(VideoConfig)
    log_every_frames: int = setting(capped(2000), POSITIVE_INT)  # train/* metrics: averaged over this span
    checkpoint: CheckpointConfig = setting(CheckpointConfig)
    trainer: TrainerConfig = setting(TrainerConfig)
    perf: PerfConfig = setting(PerfConfig)
    mlflow: MlflowConfig = setting(MlflowConfig)
    agent: AgentConfig = setting(AgentConfig)
    task: TaskConfig = setting(TaskConfig)
    preset: Any = setting(None, optional=True)  # a preset file without `@package _global_` lands here


# Ranges of agent hyperparameters, by keyword name, wherever an agent's __init__ takes them (their
# types are the annotations of that __init__; their values, conf/agent/*.yaml).
MODEL_RANGES: dict[str, Allowed] = {
    "lr": POSITIVE,
    "aug_lr": POSITIVE,
    "alpha_lr": POSITIVE,
    "feature_dim": POSITIVE_INT,
    "hidden_dim": POSITIVE_INT,
    "similarity_dim": POSITIVE_INT,
    "critic_target_tau": UNIT_INTERVAL,
    "encoder_target_tau": UNIT_INTERVAL,
    "momentum_tau": UNIT_INTERVAL,
    "stddev_clip": POSITIVE,
    "num_expl_steps": NON_NEGATIVE_INT,
    "shift_pad": NON_NEGATIVE_INT,
    "sigma_init": POSITIVE,
    "num_views": POSITIVE_INT,
    "alpha": NON_NEGATIVE,
    "lam": NON_NEGATIVE,
    "view_mixing": one_of(("features", "per_view_norm"), "'features' or 'per_view_norm'"),
    "aug_optimizer": one_of(("sgd", "adam"), "'sgd' or 'adam'"),
    "shift_units": one_of(SHIFT_UNITS, "'pixels' or 'normalized'"),
    "batchstats_ref_rate": Allowed(lambda v: 0 < v <= 1, "a number in (0, 1]"),
    "update_bn_mode": one_of(("train", "eval"), "'train' or 'eval'"),
    "log_every_frames": POSITIVE_INT,
    "critic_target_update_every_steps": POSITIVE_INT,
    "actor_update_every_steps": POSITIVE_INT,
    "init_temperature": POSITIVE,
}
# Model keys that are mappings with a schema of their own.
MODEL_MAPPINGS: dict[str, type] = {"stddev_schedule": ScheduleConfig}


def defaults(cls: type = TrainConfig) -> dict[str, Any]:
    """The schema's defaults as a nested mapping (keys without a default are left out)."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if f.metadata.get("optional"):
            continue
        if f.default_factory is not MISSING:
            nested = defaults(f.default_factory)
            if nested:
                out[f.name] = nested
        elif f.default is not MISSING:
            out[f.name] = f.default
    return out


SCHEMA_CONFIG_NAME = "schema"  # listed first in conf/config.yaml's defaults


def register() -> None:
    """Make the defaults available to Hydra as the ``schema`` config (idempotent)."""
    from hydra.core.config_store import ConfigStore
    from omegaconf import OmegaConf

    register_resolvers()
    ConfigStore.instance().store(name=SCHEMA_CONFIG_NAME, node=OmegaConf.create(defaults()))
