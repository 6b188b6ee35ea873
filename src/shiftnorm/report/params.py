"""The run grid of a profile, read from the composed pipeline config (``params.yaml``)."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from shiftnorm.report import ReportError

_NAME = re.compile(r"^[A-Za-z0-9_.]+$")  # safe as part of a run folder name


@dataclass(frozen=True)
class Profile:
    name: str
    agents: tuple[str, ...]
    tasks: tuple[str, ...]
    seeds: tuple[int, ...]
    task_cfg: dict[str, dict[str, Any]] = field(default_factory=dict)  # params.yaml `tasks.<name>`, if any

    def task_action_repeat(self, task: str) -> int | None:
        """The configured action repeat; only used to label runs that have no metrics.json."""
        value = self.task_cfg.get(task, {}).get("action_repeat")
        return value if isinstance(value, int) and not isinstance(value, bool) and value > 0 else None


def _names(path: Path, profile: dict[str, Any], key: str) -> tuple[str, ...]:
    value = profile.get(key)
    if value is None:
        raise ReportError(f"{path}: missing key profile.{key}")
    if not isinstance(value, list) or not value:
        raise ReportError(f"{path}: profile.{key} must be a non-empty list, got {value!r}")
    for item in value:
        if not isinstance(item, str) or not _NAME.match(item):
            raise ReportError(
                f"{path}: profile.{key} has a bad name {item!r} (letters, digits, _ and . only)"
            )
    if len(set(value)) != len(value):
        raise ReportError(f"{path}: profile.{key} lists a name twice: {value!r}")
    return tuple(value)


def load_profile(path: Path) -> Profile:
    """Profile name, agents, tasks and seeds from ``path``; ReportError naming the bad key otherwise."""
    if not path.is_file():
        raise ReportError(f"{path}: no such file")
    try:
        params = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ReportError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(params, dict):
        raise ReportError(f"{path}: expected a mapping at the top level, got {type(params).__name__}")
    profile = params.get("profile")
    if not isinstance(profile, dict):
        raise ReportError(f"{path}: missing key profile (a mapping with name, agents, tasks, seeds)")
    name = profile.get("name")
    if name is None:
        raise ReportError(f"{path}: missing key profile.name")
    if not isinstance(name, str) or not _NAME.match(name):
        raise ReportError(f"{path}: profile.name must be a plain name, got {name!r}")
    agents = _names(path, profile, "agents")
    tasks = _names(path, profile, "tasks")
    seeds = profile.get("seeds")
    if seeds is None:
        raise ReportError(f"{path}: missing key profile.seeds")
    if (
        not isinstance(seeds, list)
        or not seeds
        or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)
    ):
        raise ReportError(f"{path}: profile.seeds must be a non-empty list of integers, got {seeds!r}")
    if len(set(seeds)) != len(seeds):
        raise ReportError(f"{path}: profile.seeds lists a seed twice: {seeds!r}")
    tasks_block = params.get("tasks")
    task_cfg = (
        {k: v for k, v in tasks_block.items() if isinstance(v, dict)} if isinstance(tasks_block, dict) else {}
    )
    return Profile(name, agents, tasks, tuple(seeds), task_cfg)
