"""Every agent config in conf/agent/ must build and run real updates: a new agent cannot skip this."""

import math

import hydra
import pytest

from shiftnorm.train import CONF_DIR

from .agent_harness import fit_on, random_batch
from .conftest import TINY, compose_config

AGENTS = sorted(p.stem for p in (CONF_DIR / "agent").glob("*.yaml"))
BASELINES = {"random"}  # the learning check's uniform random policy: no networks, no updates
LEARNERS = [a for a in AGENTS if a not in BASELINES]


def test_the_agent_group_holds_the_paper_agents():
    assert {"drqv2", "shiftnorm", "shiftnorm_critic", "shiftnorm_xstats", "shiftnorm_hdist"} <= set(AGENTS)


@pytest.mark.parametrize("name", LEARNERS)
def test_agent_config_runs_two_updates(name):
    cfg = compose_config([f"agent={name}", *TINY])
    assert cfg.agent.name == name
    agent = hydra.utils.instantiate(cfg.agent.model, obs_shape=(9, 84, 84), action_shape=(2,))
    trainer = fit_on(agent, [random_batch((9, 84, 84), 2, seed=s, frames=5000 + 4 * s) for s in range(2)])
    assert trainer.global_step == 2 * len(trainer.optimizers)
    logged = agent._last_logged
    assert math.isfinite(logged["train/critic_loss"]) and math.isfinite(logged["train/actor_loss"])


def test_the_random_baseline_runs_through_the_same_loop_without_updates():
    tiny = [o for o in TINY if not o.startswith("agent.model.")]  # it has no networks to size
    cfg = compose_config(["agent=random", *tiny])
    agent = hydra.utils.instantiate(cfg.agent.model, obs_shape=(9, 84, 84), action_shape=(2,))
    trainer = fit_on(agent, [random_batch((9, 84, 84), 2, seed=s, frames=5000 + 4 * s) for s in range(2)])
    assert trainer.global_step == 0 and not list(agent.parameters())
    assert math.isfinite(agent._last_logged["train/batch_reward"])
