"""Validation of the composed config, before any env, replay, folder or MLflow run is created.

Every problem becomes one line naming the key, the value and what is allowed; ``shiftnorm-train``
prints them and exits with code 2. Agent hyperparameters are checked against the ``__init__``
signature of the agent class named by ``agent.model._target_``, so a new agent needs no schema
entry here, only its own ranges if it adds new kinds of values.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from omegaconf import DictConfig, OmegaConf

from shiftnorm.agents.execution import COMPILE_MODES
from shiftnorm.replay.storage import FRAME_LOCATIONS


class ConfigError(ValueError):
    """One or more invalid config values; ``errors`` holds one line each."""

    def __init__(self, errors: list[str]) -> None:
        super().__init__("\n".join(errors))
        self.errors = errors


@dataclass(frozen=True)
class Rule:
    types: tuple[type, ...]
    check: Callable[[Any], bool] = lambda v: True
    allowed: str = ""


def _int(check: Callable[[Any], bool] = lambda v: True, allowed: str = "") -> Rule:
    return Rule((int,), check, allowed)


POSITIVE_INT = _int(lambda v: v > 0, "an integer > 0")
NON_NEGATIVE_INT = _int(lambda v: v >= 0, "an integer >= 0")
POSITIVE_FLOAT = Rule((int, float), lambda v: v > 0, "a number > 0")
UNIT_FLOAT = Rule((int, float), lambda v: 0 <= v <= 1, "a number in [0, 1]")
BOOL = Rule((bool,), allowed="true or false")
STR = Rule((str,), allowed="a string")
OPT_STR = Rule((str, type(None)), allowed="a string or null")
ANY = Rule((object,))

# Top-level and group keys of conf/ (the agent's model block is checked against its class).
SCHEMA: dict[str, Any] = {
    "seed": NON_NEGATIVE_INT,
    "run_name": STR,
    "run_dir": STR,
    "resume": Rule((str,), lambda v: bool(v), "'auto', 'never' or a checkpoint path"),
    "env": {
        "image_size": _int(lambda v: v >= 16, "an integer >= 16"),
        "frame_stack": POSITIVE_INT,
        "render": {"shadows": BOOL, "reflections": BOOL, "skybox": BOOL, "multisampling": BOOL},
    },
    "eval_every_frames": NON_NEGATIVE_INT,
    "num_eval_episodes": POSITIVE_INT,
    "log_every_frames": POSITIVE_INT,
    "checkpoint": {"dir": STR, "every_frames": NON_NEGATIVE_INT, "keep_last": POSITIVE_INT},
    "trainer": {
        "accelerator": Rule(
            (str,), lambda v: v in ("auto", "cpu", "gpu", "cuda", "mps"), "auto, cpu, gpu, cuda or mps"
        ),
        "precision": Rule(
            (str, int),
            lambda v: str(v) in ("32-true", "32", "bf16-mixed", "16-mixed"),
            "32-true, bf16-mixed or 16-mixed",
        ),
    },
    "perf": {
        "channels_last": BOOL,
        "compile": BOOL,
        "compile_mode": Rule((str,), lambda v: v in COMPILE_MODES, ", ".join(COMPILE_MODES)),
        "replay_frames": Rule((str,), lambda v: v in FRAME_LOCATIONS, ", ".join(FRAME_LOCATIONS)),
    },
    "mlflow": {"tracking_uri": OPT_STR, "experiment_name": STR, "artifact_location": OPT_STR},
    "preset": ANY,
    "agent": {
        "name": STR,
        "replay": {
            "capacity": POSITIVE_INT,
            "nstep": POSITIVE_INT,
            "discount": UNIT_FLOAT,
            "batch_size": POSITIVE_INT,
        },
        "loop": {"num_seed_frames": NON_NEGATIVE_INT, "update_every_steps": POSITIVE_INT},
        "model": ANY,  # checked against the agent class below
    },
    "task": {
        "name": STR,
        "action_repeat": POSITIVE_INT,
        "camera_id": NON_NEGATIVE_INT,
        "num_train_frames": POSITIVE_INT,
        "stddev_schedule": {"init": POSITIVE_FLOAT, "final": POSITIVE_FLOAT, "duration_steps": POSITIVE_INT},
    },
}

# Ranges for agent hyperparameters, by keyword name, wherever an agent uses them.
MODEL_RULES: dict[str, Rule] = {
    "lr": POSITIVE_FLOAT,
    "aug_lr": POSITIVE_FLOAT,
    "alpha_lr": POSITIVE_FLOAT,
    "feature_dim": POSITIVE_INT,
    "hidden_dim": POSITIVE_INT,
    "similarity_dim": POSITIVE_INT,
    "critic_target_tau": UNIT_FLOAT,
    "encoder_target_tau": UNIT_FLOAT,
    "momentum_tau": UNIT_FLOAT,
    "stddev_clip": POSITIVE_FLOAT,
    "num_expl_steps": NON_NEGATIVE_INT,
    "shift_pad": NON_NEGATIVE_INT,
    "sigma_init": POSITIVE_FLOAT,
    "num_views": POSITIVE_INT,
    "alpha": Rule((int, float), lambda v: v >= 0, "a number >= 0"),
    "lam": Rule((int, float), lambda v: v >= 0, "a number >= 0"),
    "view_mixing": Rule(
        (str,), lambda v: v in ("features", "per_view_norm"), "'features' or 'per_view_norm'"
    ),
    "aug_optimizer": Rule((str,), lambda v: v in ("sgd", "adam"), "'sgd' or 'adam'"),
    "batchstats_ref_rate": Rule((int, float), lambda v: 0 < v <= 1, "a number in (0, 1]"),
    "update_bn_mode": Rule((str,), lambda v: v in ("train", "eval"), "'train' or 'eval'"),
    "log_every_frames": POSITIVE_INT,
    "critic_target_update_every_steps": POSITIVE_INT,
    "actor_update_every_steps": POSITIVE_INT,
    "init_temperature": POSITIVE_FLOAT,
}


def _type_ok(value: Any, rule: Rule) -> bool:
    if rule.types == (object,):
        return True
    if isinstance(value, bool) and bool not in rule.types:
        return False  # true/false is not an integer here
    return isinstance(value, rule.types)


def _describe(rule: Rule) -> str:
    return rule.allowed or " or ".join(t.__name__ for t in rule.types)


def _check_tree(node: Any, schema: dict[str, Any], prefix: str, errors: list[str]) -> None:
    if not isinstance(node, dict):
        errors.append(f"{prefix.rstrip('.')}: expected a mapping, got {node!r}")
        return
    for key in node:
        if key not in schema:
            allowed = ", ".join(sorted(schema))
            errors.append(f"{prefix}{key}: unknown key (allowed here: {allowed})")
    for key, rule in schema.items():
        name = f"{prefix}{key}"
        if key not in node:
            if key != "preset":
                errors.append(f"{name}: missing")
            continue
        value = node[key]
        if isinstance(rule, dict):
            _check_tree(value, rule, f"{name}.", errors)
        elif not _type_ok(value, rule) or not rule.check(value):
            errors.append(f"{name}={value!r}: allowed {_describe(rule)}")


def _agent_class(target: Any) -> type | None:
    if not isinstance(target, str) or "." not in target:
        return None
    module_name, _, cls_name = target.rpartition(".")
    try:
        return getattr(importlib.import_module(module_name), cls_name)
    except (ImportError, AttributeError):
        return None


def _check_model(model: Any, errors: list[str]) -> None:
    if not isinstance(model, dict) or "_target_" not in model:
        errors.append("agent.model._target_: missing (the agent class to instantiate)")
        return
    cls = _agent_class(model["_target_"])
    if cls is None:
        errors.append(f"agent.model._target_={model['_target_']!r}: not an importable agent class")
        return
    params = inspect.signature(cls.__init__).parameters
    supplied_by_train = {"self", "obs_shape", "action_shape"}
    for key, value in model.items():
        if key == "_target_":
            continue
        if key not in params:
            allowed = ", ".join(p for p in params if p not in supplied_by_train)
            errors.append(f"agent.model.{key}: unknown key for {cls.__name__} (allowed: {allowed})")
        elif key in MODEL_RULES:
            rule = MODEL_RULES[key]
            if not _type_ok(value, rule) or not rule.check(value):
                errors.append(f"agent.model.{key}={value!r}: allowed {_describe(rule)}")
    for name, p in params.items():
        if name not in supplied_by_train and p.default is inspect.Parameter.empty and name not in model:
            errors.append(f"agent.model.{name}: missing (required by {cls.__name__})")


def _check_cross(cfg: dict[str, Any], errors: list[str]) -> None:
    """Constraints between keys: units, divisibility, task and camera."""
    task, agent = cfg.get("task", {}), cfg.get("agent", {})
    repeat = task.get("action_repeat")
    if not isinstance(repeat, int) or isinstance(repeat, bool) or repeat <= 0:
        return
    frame_keys = {
        "task.num_train_frames": task.get("num_train_frames"),
        "eval_every_frames": cfg.get("eval_every_frames"),
        "agent.loop.num_seed_frames": agent.get("loop", {}).get("num_seed_frames"),
        "checkpoint.every_frames": cfg.get("checkpoint", {}).get("every_frames"),
    }
    for key, value in frame_keys.items():
        if isinstance(value, int) and not isinstance(value, bool) and value % repeat:
            errors.append(
                f"{key}={value}: must be a multiple of task.action_repeat={repeat} "
                f"(one env step = {repeat} frames)"
            )
    replay = agent.get("replay", {})
    capacity, batch = replay.get("capacity"), replay.get("batch_size")
    if isinstance(capacity, int) and isinstance(batch, int) and capacity < batch:
        errors.append(f"agent.replay.capacity={capacity}: must be >= agent.replay.batch_size={batch}")
    budget, seed_frames = task.get("num_train_frames"), agent.get("loop", {}).get("num_seed_frames")
    if isinstance(budget, int) and isinstance(seed_frames, int) and seed_frames >= budget:
        errors.append(
            f"agent.loop.num_seed_frames={seed_frames}: must be < task.num_train_frames={budget} "
            "(no update would run)"
        )
    name = task.get("name")
    if isinstance(name, str):
        from shiftnorm.envs.dmc import PAPER_TASKS, num_cameras, split_task_name

        try:
            split_task_name(name)
        except ValueError:
            errors.append(f"task.name={name!r}: unknown task (paper tasks: {', '.join(PAPER_TASKS)})")
            return
        camera = task.get("camera_id")
        if isinstance(camera, int) and not isinstance(camera, bool):
            ncam = num_cameras(name)
            if not 0 <= camera < ncam:
                errors.append(f"task.camera_id={camera}: {name} has cameras 0..{ncam - 1}")


def validate(cfg: DictConfig) -> None:
    """Raise ConfigError listing every invalid value; returns silently when the config is good."""
    errors: list[str] = []
    try:
        container = OmegaConf.to_container(cfg, resolve=True)
    except Exception as exc:  # an interpolation that cannot resolve
        raise ConfigError(
            [f"config: cannot resolve ({exc.__class__.__name__}: {exc})".splitlines()[0]]
        ) from None
    assert isinstance(container, dict)
    _check_tree(container, SCHEMA, "", errors)
    _check_model(container.get("agent", {}).get("model"), errors)
    _check_cross(container, errors)
    if errors:
        raise ConfigError(errors)
