"""The run grid of a pipeline profile, shared by its writer (``shiftnorm-pipeline``) and its reader
(``shiftnorm-report``): ``params.yaml``'s profile, each run's name and its results folder.

Light to import (pyyaml only), so both sides agree on one set of rules and one folder layout.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

RESULTS_DIR = "results"  # the pipeline stages' outputs; runs/ holds ad-hoc shiftnorm-train runs
PROFILE_KEYS = ("name", "agents", "tasks", "seeds", "train")
_NAME = re.compile(r"^[A-Za-z0-9_.]+$")  # safe as part of a run folder name and a DVC stage name


def run_name(agent: str, task: str, seed: int) -> str:
    """``<agent>-<task>-s<seed>``, as conf/config.yaml's ``run_name`` composes it."""
    return f"{agent}-{task}-s{seed}"


def run_folder(runs_root: Path, profile: str, agent: str, task: str, seed: int) -> Path:
    """Where the pipeline writes one run's stage outputs and the report reads them."""
    return runs_root / profile / run_name(agent, task, seed)


class ProfileError(ValueError):
    """Bad params.yaml: one line naming the file and the bad key."""

    def __init__(self, message: str, missing: str | None = None) -> None:
        super().__init__(message)
        self.missing = missing  # the dotted key, where the problem is that it is absent


@dataclass(frozen=True)
class Profile:
    name: str
    agents: tuple[str, ...]
    tasks: tuple[str, ...]
    seeds: tuple[int, ...]
    task_cfg: dict[str, dict[str, Any]] = field(default_factory=dict)  # params.yaml `tasks.<name>`, if any
    train: dict[str, Any] = field(default_factory=dict)  # training-config values over conf/config.yaml

    def task_action_repeat(self, task: str) -> int | None:
        """The configured action repeat; only used to label runs that have no metrics.json."""
        value = self.task_cfg.get(task, {}).get("action_repeat")
        return value if isinstance(value, int) and not isinstance(value, bool) and value > 0 else None

    def as_mapping(self) -> dict[str, Any]:
        """The profile as params.yaml holds it (lists, so messages print it as the file does)."""
        return {
            "name": self.name,
            "agents": list(self.agents),
            "tasks": list(self.tasks),
            "seeds": list(self.seeds),
            "train": self.train,
        }


def _names(path: Path, profile: dict[str, Any], key: str) -> tuple[str, ...]:
    value = profile[key]
    if not isinstance(value, list) or not value:
        raise ProfileError(f"{path}: profile.{key} must be a non-empty list, got {value!r}")
    for item in value:
        if not isinstance(item, str) or not _NAME.match(item):
            raise ProfileError(
                f"{path}: profile.{key} has a bad name {item!r} (letters, digits, _ and . only)"
            )
    if len(set(value)) != len(value):
        raise ProfileError(f"{path}: profile.{key} lists a name twice: {value!r}")
    return tuple(value)


def load_profile(path: Path) -> Profile:
    """The profile of ``path`` (a composed pipeline config); ProfileError naming the bad key otherwise.

    Every key of PROFILE_KEYS must be there before any value is checked, so a file of the wrong shape
    is named as such; names must be usable in folder and stage names, and nothing may repeat (a
    repeated cell would be trained, and counted, twice).
    """
    if not path.is_file():
        raise ProfileError(f"{path}: no such file (write it with `shiftnorm-pipeline params`)")
    try:
        params = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ProfileError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    params = {} if params is None else params  # an empty file: reported as missing its profile
    if not isinstance(params, dict):
        raise ProfileError(f"{path}: expected a mapping at the top level, got {type(params).__name__}")
    profile = params.get("profile")
    if not isinstance(profile, dict):
        raise ProfileError(f"{path}: missing key profile (a mapping with {', '.join(PROFILE_KEYS)})")
    for key in PROFILE_KEYS:
        if profile.get(key) is None:
            raise ProfileError(f"{path}: missing key profile.{key}", missing=f"profile.{key}")
    name = profile["name"]
    if not isinstance(name, str) or not _NAME.match(name):
        raise ProfileError(f"{path}: profile.name must be a plain name, got {name!r}")
    agents = _names(path, profile, "agents")
    tasks = _names(path, profile, "tasks")
    seeds = profile["seeds"]
    if (
        not isinstance(seeds, list)
        or not seeds
        or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)
    ):
        raise ProfileError(f"{path}: profile.seeds must be a non-empty list of integers, got {seeds!r}")
    if len(set(seeds)) != len(seeds):
        raise ProfileError(f"{path}: profile.seeds lists a seed twice: {seeds!r}")
    if not isinstance(profile["train"], dict):
        raise ProfileError(f"{path}: profile.train must be a mapping of training-config keys")
    tasks_block = params.get("tasks")
    task_cfg = (
        {k: v for k, v in tasks_block.items() if isinstance(v, dict)} if isinstance(tasks_block, dict) else {}
    )
    return Profile(name, agents, tasks, tuple(seeds), task_cfg, profile["train"])
