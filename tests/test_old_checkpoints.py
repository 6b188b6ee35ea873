"""Checkpoints written before the package layout changed still load and act as they did.

The files in tests/data/checkpoints_v0_1_layout/ were written by the code of commit cdeac43 (the
modules then at the top of the package). Each holds its run's last evaluation: the weights, the
eval env's random state and the return it got. ``shiftnorm-eval last_eval=true`` replays that
evaluation with today's code, so the same return to the last digit means the checkpoint's config,
hyperparameters and weights were all read back as they were written.
"""

from __future__ import annotations

from pathlib import Path

import hydra
import pytest
import torch
from omegaconf import OmegaConf

from shiftnorm.evaluate import main as eval_main
from shiftnorm.runtime.checkpoints import load_checkpoint_meta

OLD = Path(__file__).parent / "data" / "checkpoints_v0_1_layout"


@pytest.mark.parametrize("agent", ["drqv2", "shiftnorm"])
def test_a_checkpoint_of_the_old_layout_loads_strictly(agent: str) -> None:
    path = OLD / f"{agent}-final.ckpt"
    meta = load_checkpoint_meta(path, purpose="checkpoint")
    assert meta["frames"] == 1000 and meta["config"]["agent.name"] == agent
    ckpt = torch.load(path, map_location="cpu", weights_only=False)
    model = OmegaConf.create(ckpt["hyper_parameters"])
    target = {"drqv2": "shiftnorm.agents.drqv2.DrQV2", "shiftnorm": "shiftnorm.agents.shiftnorm.ShiftNorm"}
    module = hydra.utils.get_class(target[agent])(**model)
    module.load_state_dict(ckpt["state_dict"], strict=True)  # every key, every shape
    assert list(ckpt["callbacks"]) == ["FrameCheckpointer"]  # the resume callback's state is found by name


@pytest.mark.system
@pytest.mark.parametrize("agent", ["drqv2", "shiftnorm"])
def test_shiftnorm_eval_replays_the_old_checkpoints_last_evaluation(agent, tmp_path, monkeypatch, capsys):
    path = OLD / f"{agent}-final.ckpt"
    recorded = torch.load(path, map_location="cpu", weights_only=False)["last_eval"]["episode_reward"]
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    eval_main([f"checkpoint={path}", "episodes=1", "last_eval=true", "video=false"])
    assert f"return {recorded:.1f} +- 0.0 over 1 episodes" in capsys.readouterr().out
