"""Pixel SAC: the tanh-Gaussian, the temperature, the update's gradient routing and periods, a tiny run."""

import math

import hydra
import numpy as np
import pytest
import torch
from torch.distributions import Normal, TanhTransform, TransformedDistribution

from shiftnorm.agents.sac import SAC, tanh_gaussian_log_prob, tanh_gaussian_sample, temperature_loss
from shiftnorm.train import CONF_DIR

from .agent_harness import fit_on, random_batch
from .conftest import SMALL_PIXELS, TINY, compose_config, tiny_run

SMALL_OBS = (9, 16, 16)  # square, 3 stacked RGB frames; the conv encoder gives 32 features


def _agent(overrides=(), obs_shape=SMALL_OBS, action_dim=2) -> SAC:
    cfg = compose_config(["agent=sac", *TINY, *overrides])
    return hydra.utils.instantiate(cfg.agent.model, obs_shape=obs_shape, action_shape=(action_dim,))


def _params(module: torch.nn.Module) -> list[torch.Tensor]:
    return [p.detach().clone() for p in module.parameters()]


def _changed(before: list[torch.Tensor], module: torch.nn.Module) -> bool:
    return any(not torch.equal(b, p) for b, p in zip(before, module.parameters(), strict=True))


# --- the tanh-squashed Gaussian ------------------------------------------------------------------
def test_tanh_gaussian_log_prob_matches_direct_change_of_variables():
    g = torch.Generator().manual_seed(0)
    mu = torch.randn(64, 3, generator=g, dtype=torch.float64)
    log_std = torch.rand(64, 3, generator=g, dtype=torch.float64) * 3 - 2
    u = mu + log_std.exp() * torch.randn(64, 3, generator=g, dtype=torch.float64)
    u[0] = torch.tensor([8.0, -12.0, 15.0], dtype=torch.float64)  # deep in the saturated tails
    std = log_std.exp()
    direct = (
        -0.5 * ((u - mu) / std) ** 2
        - log_std
        - 0.5 * math.log(2 * math.pi)
        - torch.log(1 - torch.tanh(u) ** 2)
    ).sum(-1, keepdim=True)
    torch.testing.assert_close(tanh_gaussian_log_prob(u, mu, log_std), direct)
    # and torch's own TanhTransform density at a = tanh(u), away from the tails where atanh is exact
    dist = TransformedDistribution(Normal(mu[1:], std[1:]), TanhTransform())
    torch.testing.assert_close(
        tanh_gaussian_log_prob(u[1:], mu[1:], log_std[1:]),
        dist.log_prob(torch.tanh(u[1:])).sum(-1, keepdim=True),
    )
    # in float32, where log(1 - tanh(u)^2) of the naive form is -inf, the stable form stays finite
    lp32 = tanh_gaussian_log_prob(u.float(), mu.float(), log_std.float())
    assert torch.isfinite(lp32).all() and torch.isinf(torch.log(1 - torch.tanh(u[0].float()) ** 2)).any()
    torch.testing.assert_close(lp32.double(), direct, rtol=1e-4, atol=1e-3)


def test_tanh_gaussian_sample_is_reparameterized_with_its_own_log_prob():
    mu = torch.tensor([[0.3, -1.0]], requires_grad=True)
    log_std = torch.tensor([[-0.5, 0.2]], requires_grad=True)
    torch.manual_seed(5)
    action, log_prob = tanh_gaussian_sample(mu, log_std)
    torch.manual_seed(5)
    u = mu + log_std.exp() * torch.randn_like(mu)
    torch.testing.assert_close(action, torch.tanh(u))
    torch.testing.assert_close(log_prob, tanh_gaussian_log_prob(u, mu, log_std))
    assert action.abs().max() < 1
    action.sum().backward()  # rsample: gradients reach mean and log-std
    assert mu.grad.abs().min() > 0 and log_std.grad.abs().min() > 0


def test_actor_log_std_stays_inside_its_bounds():
    agent = _agent()
    h = torch.randn(256, agent.encoder.repr_dim) * 100  # drive the tanh to both ends
    _, log_std = agent.actor(h)
    assert log_std.min() >= -10.0 and log_std.max() <= 2.0
    assert (agent.actor.log_std_min, agent.actor.log_std_max) == (-10.0, 2.0)


# --- the temperature ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("log_pi", "direction"),
    [(0.0, -1), (5.0, +1)],  # entropy 0 above the target -2: alpha falls; entropy -5 below it: alpha rises
)
def test_temperature_step_moves_alpha_toward_the_target_entropy(log_pi, direction):
    agent = _agent()
    assert agent.target_entropy == -2.0  # -|A|
    alpha_opt = agent.configure_optimizers()[3]
    assert alpha_opt.param_groups[0]["params"] == [agent.log_alpha]
    assert alpha_opt.param_groups[0]["betas"] == (0.5, 0.999)
    alpha_before = agent.alpha.item()
    assert alpha_before == pytest.approx(0.1)  # init_temperature
    log_prob = torch.full((8, 1), log_pi, requires_grad=True)
    loss = temperature_loss(agent.log_alpha, log_prob, agent.target_entropy)
    alpha_opt.zero_grad()
    loss.backward()
    entropy = -log_pi
    # d/d log_alpha of E[alpha (-log pi - H_target)] = alpha (H - H_target)
    assert agent.log_alpha.grad.item() == pytest.approx(alpha_before * (entropy - agent.target_entropy))
    assert log_prob.grad is None  # the policy term is held fixed
    alpha_opt.step()
    assert np.sign(agent.alpha.item() - alpha_before) == direction


def test_temperature_gradient_vanishes_at_the_target_entropy():
    log_alpha = torch.tensor(math.log(0.1), requires_grad=True)
    temperature_loss(log_alpha, torch.full((4, 1), 3.0), target_entropy=-3.0).backward()
    assert log_alpha.grad.item() == pytest.approx(0.0, abs=1e-7)


# --- the update -----------------------------------------------------------------------------------
def test_critic_loss_is_the_soft_clipped_double_q_target_and_trains_encoder_and_critic_only():
    agent = _agent()
    b = random_batch(SMALL_OBS, 2)
    obs, next_obs = b.obs.float(), b.next_obs.float()
    h = agent.encoder(obs)
    with torch.no_grad():
        next_h, next_h_target = agent.encoder(next_obs), agent.encoder_target(next_obs)
    torch.manual_seed(3)
    loss, info = agent.critic_loss(
        agent.critic.trunk(h), b.action, b.reward, b.discount, next_h, next_h_target
    )
    with torch.no_grad():
        torch.manual_seed(3)
        next_action, next_log_prob = tanh_gaussian_sample(*agent.actor(next_h))
        t1, t2 = agent.critic_target(next_h_target, next_action)
        target = b.reward + b.discount * (torch.min(t1, t2) - agent.alpha * next_log_prob)
        q1, q2 = agent.critic(h, b.action)
    torch.testing.assert_close(loss, ((q1 - target) ** 2).mean() + ((q2 - target) ** 2).mean())
    torch.testing.assert_close(info["train/critic_target_q"], target.mean())
    loss.backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in agent.encoder.parameters())
    assert agent.critic.q1[0].weight.grad.abs().sum() > 0 and agent.critic.q2[0].weight.grad.abs().sum() > 0
    untouched = [agent.actor, agent.critic_target, agent.encoder_target]
    assert all(p.grad is None for m in untouched for p in m.parameters())
    assert agent.log_alpha.grad is None


def test_actor_loss_reaches_the_actor_only_never_the_encoder_or_alpha():
    agent = _agent()
    h = agent.encoder(random_batch(SMALL_OBS, 2).obs.float())
    loss, log_prob = agent.actor_loss(h.detach())
    assert log_prob.shape == (8, 1)
    loss.backward()
    assert (
        agent.actor.policy[0].weight.grad.abs().sum() > 0 and agent.actor.trunk[0].weight.grad.abs().sum() > 0
    )
    assert all(p.grad is None for p in agent.encoder.parameters())
    assert agent.log_alpha.grad is None  # alpha enters the actor loss detached


def test_actor_alpha_and_targets_update_every_second_env_step_critic_every_step():
    agent = _agent()
    nets = {
        "encoder": agent.encoder,
        "critic": agent.critic,
        "actor": agent.actor,
        "critic_target": agent.critic_target,
        "encoder_target": agent.encoder_target,
    }
    before = {k: _params(m) for k, m in nets.items()}
    alpha = agent.alpha.item()
    trainer = fit_on(agent, [random_batch(SMALL_OBS, 2, frames=5002)])  # env step 2501: odd
    assert {k for k, m in nets.items() if _changed(before[k], m)} == {"encoder", "critic"}
    assert agent.alpha.item() == alpha and trainer.global_step == 2
    assert "train/actor_loss" not in agent._last_logged and "train/critic_loss" in agent._last_logged

    before = {k: _params(m) for k, m in nets.items()}
    trainer = fit_on(agent, [random_batch(SMALL_OBS, 2, frames=5004)])  # env step 2502: even
    assert {k for k, m in nets.items() if _changed(before[k], m)} == set(nets)
    assert agent.alpha.item() != alpha and trainer.global_step == 4
    logged = agent._last_logged
    for key in ["train/actor_loss", "train/alpha", "train/alpha_loss", "train/entropy", "train/critic_q"]:
        assert math.isfinite(logged[key]), key
    assert logged["train/alpha"] == pytest.approx(agent.alpha.item())


def test_target_networks_follow_their_own_taus():
    agent = _agent()
    crit_t, enc_t = _params(agent.critic_target), _params(agent.encoder_target)
    fit_on(agent, [random_batch(SMALL_OBS, 2, frames=5004)])
    # SAC-AE: the Q heads at critic_tau 0.01, the fc + LayerNorm (critic.trunk) with the convs at 0.05
    named = zip(crit_t, agent.critic_target.named_parameters(), agent.critic.parameters(), strict=True)
    for b, (name, t), o in named:
        tau = 0.05 if name.startswith("trunk.") else 0.01
        torch.testing.assert_close(t, (1 - tau) * b + tau * o, msg=name)
    for b, t, o in zip(enc_t, agent.encoder_target.parameters(), agent.encoder.parameters(), strict=True):
        torch.testing.assert_close(t, 0.95 * b + 0.05 * o)


def test_act_phases_uniform_then_sampled_and_deterministic_eval():
    torch.manual_seed(0)
    agent = _agent()
    obs = np.random.default_rng(0).integers(0, 256, SMALL_OBS, dtype=np.uint8)
    a_eval = agent.act(obs, env_step=0, eval_mode=True)
    assert a_eval.shape == (2,) and a_eval.dtype == np.float32
    np.testing.assert_array_equal(a_eval, agent.act(obs, 10**6, True))
    with torch.no_grad():
        mu, log_std = agent.actor(agent.encoder(torch.as_tensor(obs).unsqueeze(0).float()))
    np.testing.assert_allclose(a_eval, torch.tanh(mu)[0].numpy(), rtol=1e-6)
    uniform = np.stack([agent.act(obs, 99, False) for _ in range(300)])  # num_expl_steps = 100 (TINY)
    assert uniform.min() < -0.9 and uniform.max() > 0.9 and abs(uniform.mean()) < 0.15
    sampled = np.stack([agent.act(obs, 100, False) for _ in range(400)])
    assert np.abs(sampled).max() < 1.0
    u = np.arctanh(sampled.astype(np.float64))  # pre-tanh samples: N(mu, std) of the actor
    np.testing.assert_allclose(u.std(axis=0), log_std.exp()[0].numpy(), rtol=0.15)
    np.testing.assert_allclose(u.mean(axis=0), mu[0].numpy(), atol=0.3 * log_std.exp().max().item())


def test_checkpoint_round_trip(tmp_path):
    agent = _agent()
    trainer = fit_on(agent, [random_batch(SMALL_OBS, 2, frames=5004)])
    trainer.save_checkpoint(tmp_path / "sac.ckpt")
    loaded = SAC.load_from_checkpoint(tmp_path / "sac.ckpt", map_location="cpu", weights_only=False)
    for (name, a), (_, b) in zip(agent.state_dict().items(), loaded.state_dict().items(), strict=True):
        torch.testing.assert_close(a, b, msg=name)
    opt_states = torch.load(tmp_path / "sac.ckpt", map_location="cpu", weights_only=False)["optimizer_states"]
    assert len(opt_states) == 4  # encoder, critic, actor, temperature


@pytest.mark.parametrize("task", sorted(p.stem for p in (CONF_DIR / "task").glob("*.yaml")))
def test_sac_config_composes_on_every_task(task):
    cfg = compose_config(["agent=sac", f"task={task}"])
    assert cfg.agent.name == "sac" and cfg.agent.replay.nstep == 1
    assert cfg.agent.loop.num_seed_frames % cfg.task.action_repeat == 0


# --- a tiny real run ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def sac_run(tmp_path_factory):
    # SAC updates every env step: from frame 700 on it makes the 150 updates of DrQ-v2's tiny run
    overrides = ["agent=sac", "agent.loop.num_seed_frames=700", "eval_every_frames=1000", *SMALL_PIXELS]
    return tiny_run(tmp_path_factory.mktemp("sac"), overrides)


@pytest.mark.system
def test_tiny_sac_run_logs_eval_reward_and_sac_metrics_against_frames(sac_run):
    cfg, outcome, client = sac_run
    run = client.get_run(outcome.run_id)
    assert run.info.status == "FINISHED" and run.info.run_name == "sac-cartpole_swingup-s1"
    assert isinstance(outcome.agent, SAC)
    evals = client.get_metric_history(outcome.run_id, "eval/episode_reward")
    assert [m.step for m in evals] == [0, 1000]  # env frames
    for key in [
        "train/critic_loss",
        "train/actor_loss",
        "train/critic_q",
        "train/critic_target_q",
        "train/batch_reward",
        "train/alpha",
        "train/entropy",
    ]:
        history = client.get_metric_history(outcome.run_id, key)
        steps = [m.step for m in history]
        assert steps and steps[0] >= cfg.agent.loop.num_seed_frames and steps[-1] == 1000, key
        assert all(np.isfinite(m.value) for m in history), key
    alphas = [m.value for m in client.get_metric_history(outcome.run_id, "train/alpha")]
    assert all(a > 0 for a in alphas) and alphas[0] != alphas[-1]
