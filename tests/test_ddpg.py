"""Pixel DDPG = DrQ-v2 minus the shift: the config inherits, the encoder sees raw pixels, a tiny run."""

import hydra
import numpy as np
import pytest
import torch
from hydra.errors import InstantiationException
from omegaconf import OmegaConf
from torch import nn

from shiftnorm.agents.ddpg import DDPG
from shiftnorm.agents.drqv2 import DrQV2
from shiftnorm.runtime.tracking import flatten
from shiftnorm.train import CONF_DIR

from .agent_harness import fit_on, random_batch
from .conftest import SMALL_PIXELS, TINY, compose_config, tiny_run

OBS = (9, 84, 84)


def _agent(name="ddpg", overrides=()) -> DrQV2:
    cfg = compose_config([f"agent={name}", *TINY, *overrides])
    return hydra.utils.instantiate(cfg.agent.model, obs_shape=OBS, action_shape=(2,))


def test_ddpg_config_is_drqv2_but_name_class_and_shift():
    ddpg = flatten(OmegaConf.to_container(compose_config(["agent=ddpg"]).agent, resolve=True))
    drqv2 = flatten(OmegaConf.to_container(compose_config(["agent=drqv2"]).agent, resolve=True))
    assert set(ddpg) == set(drqv2)
    differing = {k for k in ddpg if ddpg[k] != drqv2[k]}
    assert differing == {"name", "model._target_", "model.shift_pad"}
    assert ddpg["model.shift_pad"] == 0
    # "vanilla" keeps DrQ-v2's n-step returns and the task's stddev schedule (see conf/agent/ddpg.yaml)
    assert ddpg["replay.nstep"] == 3 and ddpg["model.stddev_schedule.duration_steps"] == 100000


def test_ddpg_has_no_augmentation_and_refuses_a_shift():
    agent = _agent()
    assert isinstance(agent, DDPG) and isinstance(agent.aug, nn.Identity)
    with pytest.raises(InstantiationException, match="shift_pad must be 0"):
        _agent(overrides=["agent.model.shift_pad=4"])


def _encoder_inputs_of_one_update(agent: DrQV2, batch) -> list[torch.Tensor]:
    seen: list[torch.Tensor] = []
    handle = agent.encoder.register_forward_hook(lambda m, args, out: seen.append(args[0].detach().clone()))
    fit_on(agent, [batch])
    handle.remove()
    return seen


def test_ddpg_update_encodes_the_stored_pixels_where_drqv2_shifts_them():
    batch = random_batch(OBS, 2, seed=1)
    ddpg_seen = _encoder_inputs_of_one_update(_agent(), batch)
    assert len(ddpg_seen) == 2  # obs (with gradient), next_obs (target)
    torch.testing.assert_close(ddpg_seen[0], batch.obs.float(), rtol=0, atol=0)
    torch.testing.assert_close(ddpg_seen[1], batch.next_obs.float(), rtol=0, atol=0)
    torch.manual_seed(0)
    drqv2_seen = _encoder_inputs_of_one_update(_agent("drqv2"), batch)
    assert not torch.equal(drqv2_seen[0], batch.obs.float())  # the contrast: DrQ-v2 sees shifted pixels


def test_ddpg_update_trains_encoder_critic_actor_and_moves_the_target():
    agent = _agent()
    before = {n: [p.detach().clone() for p in m.parameters()] for n, m in agent.named_children()}
    trainer = fit_on(agent, [random_batch(OBS, 2, seed=s, frames=5000 + 4 * s) for s in range(2)])
    assert trainer.global_step == 2 * 3  # encoder, critic, actor each step once per update
    for name in ["encoder", "critic", "actor", "critic_target"]:
        after = list(getattr(agent, name).parameters())
        assert any(not torch.equal(b, a) for b, a in zip(before[name], after, strict=True)), name
    for key in ["train/critic_loss", "train/actor_loss", "train/critic_q", "train/stddev"]:
        assert np.isfinite(agent._last_logged[key]), key


@pytest.mark.parametrize("task", sorted(p.stem for p in (CONF_DIR / "task").glob("*.yaml")))
def test_ddpg_config_composes_on_every_task(task):
    cfg = compose_config(["agent=ddpg", f"task={task}"])
    assert cfg.agent.model.stddev_schedule == cfg.task.stddev_schedule


@pytest.fixture(scope="module")
def ddpg_run(tmp_path_factory):
    return tiny_run(tmp_path_factory.mktemp("ddpg"), ["agent=ddpg", "eval_every_frames=1000", *SMALL_PIXELS])


@pytest.mark.system
def test_tiny_ddpg_run_logs_eval_reward_against_frames(ddpg_run):
    cfg, outcome, client = ddpg_run
    run = client.get_run(outcome.run_id)
    assert run.info.status == "FINISHED" and run.info.run_name == "ddpg-cartpole_swingup-s1"
    assert isinstance(outcome.agent, DDPG)
    evals = client.get_metric_history(outcome.run_id, "eval/episode_reward")
    assert [m.step for m in evals] == [0, 1000]  # env frames
    for key in [
        "train/critic_loss",
        "train/actor_loss",
        "train/critic_q",
        "train/batch_reward",
        "train/stddev",
    ]:
        history = client.get_metric_history(outcome.run_id, key)
        steps = [m.step for m in history]
        assert steps and steps[0] >= cfg.agent.loop.num_seed_frames and steps[-1] == 1000, key
        assert all(np.isfinite(m.value) for m in history), key
