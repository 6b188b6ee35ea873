"""Validation of the composed config, before any env, replay, folder or MLflow run is created.

Every problem becomes one line naming the key, the value and what is allowed; ``shiftnorm-train``
prints them and exits with code 2. Types, defaults and ranges come from one place,
``shiftnorm.config.keys``; an agent's ``model`` block is checked against the ``__init__`` annotations of
the class its ``_target_`` names (ranges: ``schema.MODEL_RANGES``), so a new agent needs no entry
here. Then come the constraints between keys, and the checks of values whose effect would otherwise
show only later: a first update that could not draw a batch, a replay or a batch larger than the
memory there is (``shiftnorm.config.memory``), an evaluation, checkpoint or log cadence that would
never trigger.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import math
import types
import typing
from typing import Any

from omegaconf import DictConfig, OmegaConf

from shiftnorm.config.keys import MODEL_MAPPINGS, MODEL_RANGES, Allowed, TrainConfig
from shiftnorm.config.memory import check_batch_memory, check_replay_memory
from shiftnorm.config.memory import is_int as _is_int
from shiftnorm.paper import DMC_EPISODE_FRAMES


class ConfigError(ValueError):
    """One or more invalid config values; ``errors`` holds one line each."""

    def __init__(self, errors: list[str]) -> None:
        super().__init__("\n".join(errors))
        self.errors = errors


def type_ok(value: Any, annotation: Any) -> bool:
    """Does ``value`` (from YAML: dict, list, str, int, float, bool, None) have the annotated type?"""
    if annotation is Any or annotation is inspect.Parameter.empty:
        return True
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        return any(type_ok(value, a) for a in args)
    if annotation is type(None):
        return value is None
    if annotation is bool:
        return isinstance(value, bool)
    if annotation is int:
        return _is_int(value)
    if annotation is float:
        return _is_int(value) or isinstance(value, float)
    if annotation is str:
        return isinstance(value, str)
    if annotation is dict or origin is dict or dataclasses.is_dataclass(annotation):
        return isinstance(value, dict)
    if origin in (tuple, list) or annotation in (tuple, list):
        if not isinstance(value, (list, tuple)):
            return False
        if origin is tuple and args and args[-1] is not Ellipsis:
            return len(value) == len(args) and all(type_ok(v, a) for v, a in zip(value, args, strict=True))
        return all(type_ok(v, args[0]) for v in value) if args else True
    return isinstance(value, annotation) if isinstance(annotation, type) else True


def describe(annotation: Any) -> str:
    """What a type annotation allows, in words."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(describe(a) for a in args)
    if origin is tuple and args and args[-1] is not Ellipsis:
        return f"a list of {len(args)} ({', '.join(describe(a) for a in args)})"
    if origin in (tuple, list) or annotation in (tuple, list):
        return "a list"
    if annotation is dict or origin is dict or dataclasses.is_dataclass(annotation):
        return "a mapping"
    names = {bool: "true or false", int: "an integer", float: "a number", str: "a string", type(None): "null"}
    return names.get(annotation, getattr(annotation, "__name__", str(annotation)))


def _check_value(name: str, value: Any, annotation: Any, allowed: Allowed | None, errors: list[str]) -> None:
    if not type_ok(value, annotation):
        errors.append(f"{name}={value!r}: allowed {allowed.text if allowed else describe(annotation)}")
    elif allowed is not None and not allowed.check(value):
        errors.append(f"{name}={value!r}: allowed {allowed.text}")


def check_mapping(node: Any, schema: type, prefix: str, errors: list[str]) -> None:
    """Check ``node`` against the dataclass ``schema``: unknown and missing keys, types, ranges."""
    if not isinstance(node, dict):
        errors.append(f"{prefix.rstrip('.')}={node!r}: allowed a mapping")
        return
    hints = typing.get_type_hints(schema)
    fields = {f.name: f for f in dataclasses.fields(schema)}
    for key in node:
        if key not in fields:
            errors.append(f"{prefix}{key}: unknown key (allowed here: {', '.join(sorted(fields))})")
    for key, f in fields.items():
        name, annotation = f"{prefix}{key}", hints[key]
        if key not in node:
            if not f.metadata.get("optional"):
                errors.append(f"{name}: missing")
        elif dataclasses.is_dataclass(annotation):
            check_mapping(node[key], annotation, f"{name}.", errors)
        else:
            _check_value(name, node[key], annotation, f.metadata.get("allowed"), errors)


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
    hints = typing.get_type_hints(cls.__init__)
    supplied_by_train = {"self", "obs_shape", "action_shape"}
    for key, value in model.items():
        if key == "_target_":
            continue
        name = f"agent.model.{key}"
        if key not in params:
            allowed = ", ".join(p for p in params if p not in supplied_by_train)
            errors.append(f"{name}: unknown key for {cls.__name__} (allowed: {allowed})")
        elif key in MODEL_MAPPINGS and isinstance(value, dict):
            check_mapping(value, MODEL_MAPPINGS[key], f"{name}.", errors)
        else:
            _check_value(name, value, hints.get(key, Any), MODEL_RANGES.get(key), errors)
    for name, p in params.items():
        if name not in supplied_by_train and p.default is inspect.Parameter.empty and name not in model:
            errors.append(f"agent.model.{name}: missing (required by {cls.__name__})")


def _ints(*values: Any) -> bool:
    return all(_is_int(v) for v in values)


def _check_units(cfg: dict[str, Any], repeat: int, errors: list[str]) -> None:
    task, agent = cfg["task"], cfg["agent"]
    frame_keys = {
        "task.num_train_frames": task.get("num_train_frames"),
        "eval_every_frames": cfg.get("eval_every_frames"),
        "agent.loop.num_seed_frames": agent["loop"].get("num_seed_frames"),
        "checkpoint.every_frames": cfg.get("checkpoint", {}).get("every_frames"),
    }
    for key, value in frame_keys.items():
        if _is_int(value) and value % repeat:
            errors.append(
                f"{key}={value}: must be a multiple of task.action_repeat={repeat} "
                f"(one env step = {repeat} frames)"
            )


def _check_budget(cfg: dict[str, Any], errors: list[str]) -> None:
    """Seed frames, cadences and the capacity against the frame budget."""
    task, agent = cfg["task"], cfg["agent"]
    budget, seed_frames = task.get("num_train_frames"), agent["loop"].get("num_seed_frames")
    if not _ints(budget):
        return
    if _is_int(seed_frames) and seed_frames >= budget:
        errors.append(
            f"agent.loop.num_seed_frames={seed_frames}: must be < task.num_train_frames={budget} "
            "(no update would run)"
        )
    cadences = {
        "eval_every_frames": (
            cfg.get("eval_every_frames"),
            "only the untrained policy at frame 0 would be evaluated; 0 switches evaluation off",
        ),
        "checkpoint.every_frames": (
            cfg.get("checkpoint", {}).get("every_frames"),
            "no periodic checkpoint would be written; 0 means only on a stop signal",
        ),
        "log_every_frames": (cfg.get("log_every_frames"), "no train/* metric would be logged"),
    }
    for key, (value, consequence) in cadences.items():
        if _is_int(value) and value > budget:
            errors.append(
                f"{key}={value}: above task.num_train_frames={budget}, so {consequence} "
                f"(allowed: at most the budget)"
            )
    replay = agent["replay"]
    capacity, batch = replay.get("capacity"), replay.get("batch_size")
    if _ints(capacity, batch) and capacity < batch:
        errors.append(f"agent.replay.capacity={capacity}: must be >= agent.replay.batch_size={batch}")


def steps_at_first_update(num_seed_frames: int, update_every_steps: int, action_repeat: int) -> int:
    """Env steps in the replay when the stream yields its first batch (``OnlineStream.__iter__``):
    steps come in blocks of ``update_every_steps``, and a block that starts at or after the seed
    frames ends with an update."""
    block_frames = update_every_steps * action_repeat
    first_block = math.ceil(num_seed_frames / block_frames)
    return (first_block + 1) * update_every_steps


def min_seed_frames(nstep: int, update_every_steps: int, action_repeat: int) -> int:
    """The fewest seed frames (a multiple of the action repeat) whose first update can draw an
    ``nstep`` transition: the replay then holds at least ``nstep`` steps of the first episode."""
    frames = 0
    while steps_at_first_update(frames, update_every_steps, action_repeat) < nstep:
        frames += action_repeat
    return frames


def _check_first_update(cfg: dict[str, Any], repeat: int, errors: list[str]) -> None:
    """The first update must find an n-step transition: p + nstep within the first episode."""
    loop, nstep = cfg["agent"]["loop"], cfg["agent"]["replay"].get("nstep")
    seed_frames, every = loop.get("num_seed_frames"), loop.get("update_every_steps")
    if not _ints(seed_frames, every, nstep) or seed_frames < 0 or every <= 0 or nstep <= 0:
        return
    episode_steps = DMC_EPISODE_FRAMES // repeat
    if nstep > episode_steps:
        errors.append(
            f"agent.replay.nstep={nstep}: longer than an episode ({episode_steps} env steps at "
            f"task.action_repeat={repeat}); allowed: at most {episode_steps}"
        )
        return
    steps = steps_at_first_update(seed_frames, every, repeat)
    if steps < nstep:
        errors.append(
            f"agent.loop.num_seed_frames={seed_frames}: the first update comes after {steps} env steps, too "
            f"few for a {nstep}-step transition (agent.replay.nstep); allowed: at least "
            f"{min_seed_frames(nstep, every, repeat)} frames"
        )


def _check_task(task: dict[str, Any], errors: list[str]) -> None:
    name = task.get("name")
    if not isinstance(name, str):
        return
    from shiftnorm.envs.dmc import PAPER_TASKS, num_cameras, split_task_name

    try:
        split_task_name(name)
    except ValueError:
        errors.append(f"task.name={name!r}: unknown task (paper tasks: {', '.join(PAPER_TASKS)})")
        return
    camera = task.get("camera_id")
    if _is_int(camera):
        ncam = num_cameras(name)
        if not 0 <= camera < ncam:
            errors.append(f"task.camera_id={camera}: {name} has cameras 0..{ncam - 1}")


def _check_cross(cfg: dict[str, Any], errors: list[str], on_this_machine: bool) -> None:
    """Constraints between keys (units, budget, first update, memory), once each key's type is right."""
    task, agent = cfg.get("task"), cfg.get("agent")
    if not isinstance(task, dict) or not isinstance(agent, dict):
        return
    if not isinstance(agent.get("loop"), dict) or not isinstance(agent.get("replay"), dict):
        return
    repeat = task.get("action_repeat")
    if _is_int(repeat) and repeat > 0:
        _check_units(cfg, repeat, errors)
        _check_first_update(cfg, repeat, errors)
        if on_this_machine and isinstance(cfg.get("env"), dict):
            check_replay_memory(cfg, repeat, errors)
            check_batch_memory(cfg, errors)
    _check_budget(cfg, errors)
    _check_task(task, errors)


def validate(cfg: DictConfig, on_this_machine: bool = True) -> None:
    """Raise ConfigError listing every invalid value; returns silently when the config is good.

    on_this_machine=False leaves out the one check that reads this machine (the replay's frames fit
    in its free memory), for a config meant to run elsewhere: the paper grid checked on a small box.
    """
    errors: list[str] = []
    try:
        container = OmegaConf.to_container(cfg, resolve=True)
    except Exception as exc:  # an interpolation that cannot resolve
        raise ConfigError(
            [f"config: cannot resolve ({exc.__class__.__name__}: {exc})".splitlines()[0]]
        ) from None
    assert isinstance(container, dict)
    check_mapping(container, TrainConfig, "", errors)
    agent = container.get("agent")
    _check_model(agent.get("model") if isinstance(agent, dict) else None, errors)
    _check_cross(container, errors, on_this_machine)
    if errors:
        raise ConfigError(errors)
