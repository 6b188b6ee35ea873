"""hydra/launcher=slurm: the submitit job that the launcher would submit, rendered without a cluster."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest
import submitit
from hydra.core.utils import JobReturn  # noqa: F401 - the plugin imports it; fails early if hydra changed
from hydra_plugins.hydra_submitit_launcher.config import BaseQueueConf
from hydra_plugins.hydra_submitit_launcher.submitit_launcher import SlurmLauncher
from omegaconf import OmegaConf

from shiftnorm.config.compose import compose_config
from shiftnorm.config.validate import validate


def _compose(tmp_path: Path, overrides: list[str]):
    return compose_config(
        ["hydra/launcher=slurm", f"hydra.sweep.dir={tmp_path}/sweep", *overrides], return_hydra_config=True
    )


def _render_sbatch(launcher_cfg, monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> str:
    """The sbatch file submitit writes for this launcher config, as SlurmLauncher.launch builds it."""
    # submitit's Slurm executor refuses to start where no `srun` is installed; an empty one on PATH
    # lets it render (never submit) the job file.
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    srun = bin_dir / "srun"
    srun.write_text("#!/bin/sh\nexit 1\n")
    srun.chmod(srun.stat().st_mode | stat.S_IEXEC)
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    params = OmegaConf.to_container(launcher_cfg, resolve=True)
    launcher = SlurmLauncher(**{k: v for k, v in params.items() if k != "_target_"})
    params = dict(launcher.params)
    # the same split SlurmLauncher.launch makes: init keys, shared keys, slurm_-prefixed keys
    executor = submitit.AutoExecutor(
        cluster="slurm",
        folder=params.pop("submitit_folder"),
        slurm_max_num_timeout=params.pop("max_num_timeout"),
    )
    shared = set(OmegaConf.structured(BaseQueueConf).keys())
    executor.update_parameters(**{k if k in shared else f"slurm_{k}": v for k, v in params.items()})
    return executor._executor._make_submission_file_text("python -u -m submitit.core._submit FOLDER", "uid")


def test_slurm_launcher_renders_a_one_gpu_job_per_run(tmp_path, monkeypatch):
    cfg = _compose(tmp_path, ["task=walker_walk", "seed=3"])
    validate(  # the launcher is not the job's config; the job runs on the cluster, not here
        OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"]), on_this_machine=False
    )
    launcher = cfg.hydra.launcher
    assert launcher._target_.endswith("SlurmLauncher")
    text = _render_sbatch(launcher, monkeypatch, tmp_path)
    lines = text.splitlines()
    assert "#SBATCH --gpus-per-node=1" in lines
    assert "#SBATCH --cpus-per-task=8" in lines
    assert "#SBATCH --mem=64GB" in lines
    assert "#SBATCH --time=1440" in lines
    assert "#SBATCH --signal=USR2@300" in lines
    assert "export MUJOCO_GL=egl" in lines
    assert f"#SBATCH --output={tmp_path}/sweep/.submitit/%j/%j_0_log.out" in lines
    assert any(line.startswith("srun ") and "submitit.core._submit" in line for line in lines)
    # per-run outputs of a sweep: one subdir per run_name under the sweep dir
    assert cfg.hydra.sweep.subdir == "drqv2-walker_walk-s3"


def test_cluster_settings_are_overridable_on_the_command_line(tmp_path, monkeypatch):
    cfg = _compose(
        tmp_path,
        ["hydra.launcher.partition=gpu", "hydra.launcher.account=rl", "hydra.launcher.timeout_min=600"],
    )
    text = _render_sbatch(cfg.hydra.launcher, monkeypatch, tmp_path)
    for line in ("#SBATCH --partition=gpu", "#SBATCH --account=rl", "#SBATCH --time=600"):
        assert line in text.splitlines()
