"""Cells of a sweep that differ in any override have their own name, checkpoint and log folders.

Before: ``run_name`` was ``<agent>-<task>-s<seed>`` whatever else a cell set, so the cells of
``-m agent.model.aug_lr=1e-6,2e-6 seed=1`` shared ``checkpoints/<run_name>/`` and ``resume=auto``
could continue the sibling's checkpoint after a requeue. The config is Hydra's own, composed as
``shiftnorm-train`` composes it, with the cell's Hydra state set as a multirun job's is.
"""

from __future__ import annotations

import pytest
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import open_dict

from shiftnorm.config.compose import compose_config
from shiftnorm.config.keys import register_resolvers


@pytest.fixture(autouse=True)
def _clear_hydra_state():
    yield
    HydraConfig.instance().cfg = None


def cell(*overrides: str, mode: RunMode = RunMode.MULTIRUN) -> dict[str, str]:
    """run_name, checkpoint.dir and the sweep subdir of one cell, resolved in that cell's Hydra state."""
    register_resolvers()
    cfg = compose_config(list(overrides), return_hydra_config=True)
    with open_dict(cfg):
        cfg.hydra.mode = mode
    HydraConfig.instance().set_config(cfg)
    return {"name": cfg.run_name, "ckpt": cfg.checkpoint.dir, "subdir": cfg.hydra.sweep.subdir}


def test_cells_that_differ_in_another_key_get_distinct_names_and_folders():
    a = cell("agent=shiftnorm", "seed=1", "agent.model.aug_lr=1e-6")
    b = cell("agent=shiftnorm", "seed=1", "agent.model.aug_lr=2e-6")
    for key in a:
        assert a[key] != b[key], key
    prefix = "shiftnorm-cartpole_swingup-s1-"
    assert a["name"].startswith(prefix) and len(a["name"]) == len(prefix) + 8
    assert a["ckpt"] == f"checkpoints/{a['name']}" and a["subdir"] == a["name"]


def test_the_same_cell_relaunched_has_the_same_name_whatever_the_order_of_its_overrides():
    first = cell("seed=1", "agent.model.lr=0.001", "task.num_train_frames=2000")
    again = cell("task.num_train_frames=2000", "agent.model.lr=0.001", "seed=1")
    assert first == again  # resume=auto finds its own checkpoints after a requeue or a relaunch


def test_where_a_run_logs_or_resumes_is_not_part_of_its_identity():
    plain = cell("seed=2")
    assert plain["name"] == "drqv2-cartpole_swingup-s2"  # a grid over agent/task/seed keeps its names
    moved = cell("seed=2", "mlflow.tracking_uri=http://tracker:5000", "resume=never", "checkpoint.dir=/ckpt")
    assert moved["name"] == plain["name"]


def test_a_single_run_keeps_its_plain_name():
    assert cell("seed=3", "agent.model.lr=0.001", mode=RunMode.RUN)["name"] == "drqv2-cartpole_swingup-s3"


def test_an_explicit_run_name_wins():
    assert cell("seed=1", "agent.model.lr=0.001", "run_name=mine")["name"] == "mine"
