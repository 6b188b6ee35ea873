"""Where the Hydra configs live and how code outside ``shiftnorm-train`` composes them.

Light to import (hydra is imported only when composing), so the pipeline, the benchmark and the
tests can share one path and one compose call instead of each building their own.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from omegaconf import DictConfig

_SOURCE_CONF = Path(__file__).resolve().parents[3] / "conf"  # a source tree or an editable install
_PACKAGED_CONF = Path(__file__).resolve().parents[1] / "_conf"  # a wheel or `pip install .` (setup.py)
CONF_DIR = _PACKAGED_CONF if (_PACKAGED_CONF / "config.yaml").is_file() else _SOURCE_CONF


def compose_config(
    overrides: list[str] | None = None, config_name: str = "config", return_hydra_config: bool = False
) -> DictConfig:
    """``conf/<config_name>.yaml`` composed with ``overrides``, as ``shiftnorm-train`` composes it.

    ``return_hydra_config`` keeps the ``hydra`` node (launcher, sweep dir), which a plain compose drops.
    """
    from hydra import compose, initialize_config_dir

    from shiftnorm.config.keys import register

    register()  # conf/config.yaml's first default: the schema's values
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(
            config_name=config_name, overrides=list(overrides or []), return_hydra_config=return_hydra_config
        )


_NO_SUCH_OPTION = re.compile(r"Could not find '([\w/]+)/([^'/]+)'")


def composition_problem(message: str) -> str:
    """One line for a config Hydra could not compose (its exception's ``message``): for an unknown
    choice of a config group (``task=not_a_task``), the bad choice and the ones there are."""
    found = _NO_SUCH_OPTION.search(message)
    if found:
        group, choice = found.groups()
        options = sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))
        if options:
            noun = group.rsplit("/", 1)[-1]
            choices = ", ".join(options)
            return f"{group}={choice}: no such {noun}; choose one of {choices} (nothing was written)"
    return "Hydra could not compose the config (above); nothing was written"
