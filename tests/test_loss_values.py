"""Loss values, not only shapes: DrQ-v2, DDPG and SAC against their update written out by hand.

Every expected value here is built from the agents' sub-networks (encoder, trunks, Q heads, policy
MLPs) used as black boxes, plus plain tensor arithmetic for everything the update itself adds: the
clipped exploration noise, the min over the twin critics, the batch's n-step discount, the
tanh-squashed log-probability, the entropy terms, the signs and the means. The agents' helpers
(critic_loss, actor_loss, noisy_action, tanh_gaussian_*, temperature_loss) are only ever the code
under test. The Gaussian noise is the agents' own: ``torch.randn_like`` is wrapped to record each
draw and hand it back unchanged, so the expected values use the exact noise of the call.
"""

from __future__ import annotations

import copy
import math
from dataclasses import replace

import pytest
import torch
import torch.nn.functional as F
from torch import nn

from shiftnorm.agents.ddpg import DDPG
from shiftnorm.agents.drqv2 import DrQV2
from shiftnorm.agents.sac import SAC, temperature_loss

from .agent_harness import fit_on, random_batch

OBS = (9, 20, 20)  # square, 3 stacked RGB frames; the conv encoder gives 32 x 3 x 3 features
ACTION_DIM = 2
BATCH = 16
GAMMA, NSTEP = 0.99, 3
STDDEV_CLIP = 0.3
SCHEDULE = {"init": 1.0, "final": 0.2, "duration_steps": 10_000}
LOG_STD_BOUNDS = (-5.0, 2.0)
ALPHA0 = 0.5  # large enough that the entropy terms move the losses well beyond float noise
CLAMP_EPS = 1e-6  # DrQ-v2's TruncatedNormal keeps actions inside (-1 + eps, 1 - eps)
TOL = {"rtol": 1e-5, "atol": 1e-6}
TOL64 = {"rtol": 1e-4, "atol": 1e-5}  # float32 code against float64 arithmetic here


# --- recording (never altering) what the update draws and regresses on -----------------------------
def record_randn_like(mp: pytest.MonkeyPatch) -> list[torch.Tensor]:
    """Every torch.randn_like draw, in order; the value returned to the caller is the original one."""
    seen: list[torch.Tensor] = []
    original = torch.randn_like

    def recording(*args, **kwargs):
        out = original(*args, **kwargs)
        seen.append(out.detach().clone())
        return out

    mp.setattr(torch, "randn_like", recording)
    return seen


@pytest.fixture
def draws(monkeypatch: pytest.MonkeyPatch) -> list[torch.Tensor]:
    return record_randn_like(monkeypatch)


@pytest.fixture
def regressions(monkeypatch: pytest.MonkeyPatch) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """(prediction, TD target) of every F.mse_loss call: the target the critic really regresses on."""
    seen: list[tuple[torch.Tensor, torch.Tensor]] = []
    original = F.mse_loss

    def recording(input, target, *args, **kwargs):  # F.mse_loss's own argument name
        seen.append((input.detach().clone(), target.detach().clone()))
        return original(input, target, *args, **kwargs)

    monkeypatch.setattr(F, "mse_loss", recording)
    return seen


def _record_inputs(module: nn.Module) -> list[torch.Tensor]:
    seen: list[torch.Tensor] = []
    module.register_forward_pre_hook(lambda m, args: seen.append(args[0].detach().clone()))
    return seen


# --- fixed agents and batches ---------------------------------------------------------------------
def _perturb(module: nn.Module, seed: int, scale: float = 0.1) -> None:
    """Move a target copy away from its online network: equal weights could not tell them apart."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            p.add_(scale * torch.randn(p.shape, generator=g))


def _drqv2(cls: type[DrQV2]) -> DrQV2:
    torch.manual_seed(0)
    agent = cls(
        obs_shape=OBS,
        action_shape=(ACTION_DIM,),
        lr=1e-4,
        feature_dim=16,
        hidden_dim=32,
        critic_target_tau=0.01,
        stddev_schedule=SCHEDULE,
        stddev_clip=STDDEV_CLIP,
        num_expl_steps=0,
        shift_pad=4 if cls is DrQV2 else 0,
    )
    with torch.no_grad():  # spread the mean actions toward +-1 so the (-1, 1) clamp is exercised too
        agent.actor.policy[-1].weight.mul_(8.0)
    _perturb(agent.critic_target, seed=1)
    return agent


def _sac() -> SAC:
    torch.manual_seed(0)
    agent = SAC(
        obs_shape=OBS,
        action_shape=(ACTION_DIM,),
        lr=1e-4,
        feature_dim=16,
        hidden_dim=32,
        critic_target_tau=0.01,
        encoder_target_tau=0.05,
        critic_target_update_every_steps=2,
        actor_update_every_steps=2,
        init_temperature=ALPHA0,
        alpha_lr=1e-3,
        alpha_betas=(0.5, 0.999),
        log_std_bounds=LOG_STD_BOUNDS,
        target_entropy=None,
        num_expl_steps=0,
    )
    with torch.no_grad():  # pre-tanh means of a few units: the tanh correction is far from negligible
        agent.actor.policy[-1].weight.mul_(4.0)
    _perturb(agent.critic_target, seed=1)
    _perturb(agent.encoder_target, seed=2)
    return agent


def _batch(seed: int, discount: float, frames: int):
    """A replay batch whose discount is gamma^n per sample, one sample with a terminal (discount 0)."""
    b = random_batch(OBS, ACTION_DIM, batch_size=BATCH, seed=seed, frames=frames)
    d = torch.full((BATCH, 1), discount)
    d[3] = 0.0
    return replace(b, reward=b.reward * 2 - 0.5, discount=d)


# --- the update written out ------------------------------------------------------------------------
def _q_pair(critic: nn.Module, h: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    x = torch.cat([critic.trunk(h), action], dim=-1)
    return critic.q1(x), critic.q2(x)


def _mean_action(actor: nn.Module, h: torch.Tensor) -> torch.Tensor:
    return torch.tanh(actor.policy(actor.trunk(h)))


def _clipped_noise_action(mean: torch.Tensor, eps: torch.Tensor, stddev: float) -> torch.Tensor:
    """mean + clip(stddev * eps, +-c): value clamped inside (-1, 1), gradient passed straight to mean."""
    raw = mean + (stddev * eps).clamp(-STDDEV_CLIP, STDDEV_CLIP)
    return raw.clamp(-1 + CLAMP_EPS, 1 - CLAMP_EPS).detach() + (raw - raw.detach())


def _stddev(env_steps: int) -> float:
    mix = min(env_steps / SCHEDULE["duration_steps"], 1.0)
    return SCHEDULE["init"] + mix * (SCHEDULE["final"] - SCHEDULE["init"])


def _drqv2_target(agent: DrQV2, next_h, reward, discount, eps, stddev) -> torch.Tensor:
    with torch.no_grad():
        next_action = _clipped_noise_action(_mean_action(agent.actor, next_h), eps, stddev)
        t1, t2 = _q_pair(agent.critic_target, next_h, next_action)
        return reward + discount * torch.minimum(t1, t2)


def _twin_mse(q1: torch.Tensor, q2: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    return ((q1 - target) ** 2).mean() + ((q2 - target) ** 2).mean()


def _drqv2_actor_objective(agent: DrQV2, actor: nn.Module, h, eps, stddev) -> torch.Tensor:
    """-E[min(Q1, Q2)(h, a)], a the clipped-noise action of ``actor``: the DPG loss."""
    action = _clipped_noise_action(_mean_action(actor, h), eps, stddev)
    q1, q2 = _q_pair(agent.critic, h, action)
    return -torch.minimum(q1, q2).mean()


def _gaussian_head(actor: nn.Module, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    mu, raw = actor.policy(actor.trunk(h)).chunk(2, dim=-1)
    lo, hi = LOG_STD_BOUNDS
    return mu, lo + (hi - lo) * (torch.tanh(raw) + 1) / 2


def _squashed_sample(actor: nn.Module, h, eps) -> tuple[torch.Tensor, torch.Tensor]:
    """a = tanh(u), u = mu + std * eps, and log pi(a|s) in float64 (B, 1).

    log pi(a) = log N(u; mu, std) - log |da/du| with da/du = 1 - tanh(u)^2 = cosh(u)^-2, so the
    correction is + 2 log cosh(u) per action dimension.
    """
    mu, log_std = (t.double() for t in _gaussian_head(actor, h))
    u = mu + log_std.exp() * eps.double()
    log_normal = -0.5 * ((u - mu) / log_std.exp()) ** 2 - log_std - 0.5 * math.log(2 * math.pi)
    return torch.tanh(u), (log_normal + 2 * torch.log(torch.cosh(u))).sum(-1, keepdim=True)


def _sac_target(agent: SAC, next_h, next_h_target, reward, discount, eps, alpha) -> torch.Tensor:
    with torch.no_grad():
        next_action, next_log_prob = _squashed_sample(agent.actor, next_h, eps)
        t1, t2 = _q_pair(agent.critic_target, next_h_target, next_action.float())
        soft_v = torch.minimum(t1, t2).double() - alpha * next_log_prob
        return (reward.double() + discount.double() * soft_v).float()


def _sac_actor_objective(agent: SAC, actor: nn.Module, h, eps, alpha) -> tuple[torch.Tensor, torch.Tensor]:
    """E[alpha log pi(a|s) - min(Q1, Q2)(s, a)] with a reparameterized, and log pi (float64)."""
    action, log_prob = _squashed_sample(actor, h, eps)
    q1, q2 = _q_pair(agent.critic, h, action.float())
    return (alpha * log_prob - torch.minimum(q1, q2).double()).mean(), log_prob


def _alpha_objective(log_alpha: torch.Tensor, log_prob: torch.Tensor, target_entropy: float) -> torch.Tensor:
    """E[alpha (-log pi - H_target)], log pi held fixed: alpha shrinks while entropy exceeds the target."""
    return (log_alpha.exp() * (-log_prob.detach() - target_entropy)).mean()


def _step(before: nn.Module, after: nn.Module) -> list[torch.Tensor]:
    """The parameter change the update made."""
    return [(a - b).detach() for b, a in zip(before.parameters(), after.parameters(), strict=True)]


def _inner(xs: list[torch.Tensor], ys: list[torch.Tensor]) -> float:
    return sum(float((x * y).sum()) for x, y in zip(xs, ys, strict=True))


def _assert_noise_spans_the_clip(eps: torch.Tensor, stddev: float) -> None:
    """The draws must include clipped and unclipped noise, else a clip bug could go unseen."""
    scaled = (stddev * eps).abs()
    assert (scaled > STDDEV_CLIP).any() and (scaled < STDDEV_CLIP).any()


AGENTS = pytest.mark.parametrize("cls", [DrQV2, DDPG], ids=["drqv2", "ddpg"])


# --- DrQ-v2 and DDPG ---------------------------------------------------------------------------------
@AGENTS
def test_td_target_and_critic_loss_values(cls, draws, regressions):
    agent = _drqv2(cls)
    b = _batch(seed=0, discount=GAMMA**NSTEP, frames=10_000)
    stddev = 0.8
    h = agent.encoder(b.obs.float())
    with torch.no_grad():
        next_h = agent.encoder(b.next_obs.float())
    draws.clear()
    loss, info = agent.critic_loss(agent.critic.trunk(h), b.action, b.reward, b.discount, next_h, stddev)

    assert len(draws) == 1
    _assert_noise_spans_the_clip(draws[0], stddev)
    target = _drqv2_target(agent, next_h, b.reward, b.discount, draws[0], stddev)
    assert [t.shape for _, t in regressions] == [(BATCH, 1)] * 2
    for _, recorded in regressions:
        torch.testing.assert_close(recorded, target, **TOL)
    torch.testing.assert_close(info["train/critic_target_q"], target.mean(), **TOL)
    q1, q2 = _q_pair(agent.critic, h, b.action)
    torch.testing.assert_close(loss, _twin_mse(q1, q2, target), **TOL)
    torch.testing.assert_close(info["train/critic_q"], q1.mean(), **TOL)


@AGENTS
def test_actor_loss_value_and_gradient(cls, draws):
    agent = _drqv2(cls)
    h = agent.encoder(_batch(seed=1, discount=GAMMA**NSTEP, frames=10_000).obs.float()).detach()
    stddev = 0.8
    draws.clear()
    loss = agent.actor_loss(h, stddev)
    assert len(draws) == 1
    _assert_noise_spans_the_clip(draws[0], stddev)
    with torch.no_grad():  # some noisy actions leave (-1, 1): the clamp is part of what is checked
        mean = _mean_action(agent.actor, h)
        assert ((mean + (stddev * draws[0]).clamp(-STDDEV_CLIP, STDDEV_CLIP)).abs() > 1).any()
    expected = _drqv2_actor_objective(agent, agent.actor, h, draws[0], stddev)
    torch.testing.assert_close(loss, expected, **TOL)

    params = list(agent.actor.parameters())
    got = torch.autograd.grad(loss, params)
    want = torch.autograd.grad(expected, params)
    for g, w in zip(got, want, strict=True):
        torch.testing.assert_close(g, w, rtol=1e-4, atol=1e-7)


@AGENTS
def test_one_update_logs_these_values_and_steps_the_actor_up_min_q(cls, draws, regressions):
    agent = _drqv2(cls)
    b = _batch(seed=2, discount=GAMMA**NSTEP, frames=10_000)
    before = copy.deepcopy(agent)  # the networks as the critic loss saw them
    encoder_inputs = _record_inputs(agent.encoder)
    draws.clear()
    fit_on(agent, [b])

    # the encoder saw (obs, next_obs), augmented by DrQ-v2 and as stored by DDPG
    assert len(encoder_inputs) == 2 and len(draws) == 2  # target-action noise, then actor noise
    obs_in, next_obs_in = encoder_inputs
    if cls is DDPG:
        torch.testing.assert_close(obs_in, b.obs.float(), rtol=0, atol=0)
        torch.testing.assert_close(next_obs_in, b.next_obs.float(), rtol=0, atol=0)
    stddev = _stddev(b.env_steps)
    assert stddev == pytest.approx(0.6)  # mid-schedule: a stddev bug changes the noise scale
    logged = agent._last_logged
    assert logged["train/stddev"] == pytest.approx(stddev)

    # critic: the pre-update networks on the batch's own gamma^n
    with torch.no_grad():
        h = before.encoder(obs_in)
        next_h = before.encoder(next_obs_in)
        target = _drqv2_target(before, next_h, b.reward, b.discount, draws[0], stddev)
        q1, q2 = _q_pair(before.critic, h, b.action)
    assert len(regressions) == 2
    for _, recorded in regressions:
        torch.testing.assert_close(recorded, target, **TOL)
    assert logged["train/critic_loss"] == pytest.approx(_twin_mse(q1, q2, target).item(), rel=1e-5)
    assert logged["train/critic_target_q"] == pytest.approx(target.mean().item(), rel=1e-5, abs=1e-7)

    # actor: the stepped critic, the actor before its step, the features before the encoder's step
    actor0 = before.actor
    objective = _drqv2_actor_objective(agent, actor0, h, draws[1], stddev)
    assert logged["train/actor_loss"] == pytest.approx(objective.item(), rel=1e-5)
    want = torch.autograd.grad(objective, list(actor0.parameters()))
    for p, w in zip(agent.actor.parameters(), want, strict=True):
        torch.testing.assert_close(p.grad, w, rtol=1e-4, atol=1e-7)
    # the step taken has a positive inner product with grad E[min(Q1, Q2)] (= -grad of the loss)
    ascent = _inner(_step(actor0, agent.actor), [-w for w in want])
    assert ascent > 0, ascent


# --- SAC ---------------------------------------------------------------------------------------------
def test_sac_soft_td_target_and_critic_loss_values(draws, regressions):
    agent = _sac()
    b = _batch(seed=0, discount=0.9, frames=5004)  # n = 1; 0.9 so a hard-coded 0.99 shows
    h = agent.encoder(b.obs.float())
    with torch.no_grad():
        next_h, next_h_target = agent.encoder(b.next_obs.float()), agent.encoder_target(b.next_obs.float())
    draws.clear()
    loss, info = agent.critic_loss(
        agent.critic.trunk(h), b.action, b.reward, b.discount, next_h, next_h_target
    )
    assert len(draws) == 1
    target = _sac_target(agent, next_h, next_h_target, b.reward, b.discount, draws[0], ALPHA0)
    assert len(regressions) == 2
    for _, recorded in regressions:
        torch.testing.assert_close(recorded, target, **TOL64)
    torch.testing.assert_close(info["train/critic_target_q"], target.mean(), **TOL64)
    q1, q2 = _q_pair(agent.critic, h, b.action)
    torch.testing.assert_close(loss, _twin_mse(q1, q2, target), **TOL64)


def test_sac_actor_loss_value_log_prob_and_gradient(draws):
    agent = _sac()
    h = agent.encoder(_batch(seed=1, discount=0.9, frames=5004).obs.float()).detach()
    draws.clear()
    loss, log_prob = agent.actor_loss(h)
    assert len(draws) == 1
    expected, expected_log_prob = _sac_actor_objective(agent, agent.actor, h, draws[0], ALPHA0)
    torch.testing.assert_close(log_prob.double(), expected_log_prob, **TOL64)
    torch.testing.assert_close(loss.double(), expected, **TOL64)

    params = list(agent.actor.parameters())
    got = torch.autograd.grad(loss, params)
    want = torch.autograd.grad(expected.float(), params)
    for g, w in zip(got, want, strict=True):
        torch.testing.assert_close(g, w, rtol=1e-3, atol=1e-6)


@pytest.mark.parametrize("log_pi", [-4.0, 0.5])  # entropy 4 above the target -2, entropy -0.5 below it
def test_sac_temperature_loss_value(log_pi):
    log_alpha = torch.tensor(math.log(ALPHA0), requires_grad=True)
    log_prob = log_pi + 0.1 * torch.randn(BATCH, 1, generator=torch.Generator().manual_seed(0))
    loss = temperature_loss(log_alpha, log_prob, target_entropy=-2.0)
    expected = _alpha_objective(log_alpha, log_prob, -2.0)
    torch.testing.assert_close(loss, expected, **TOL)
    (grad,) = torch.autograd.grad(loss, log_alpha)
    # the gradient's sign is what moves alpha toward the target entropy: + above, - below
    assert grad.item() == pytest.approx(ALPHA0 * (-log_prob.mean().item() + 2.0), rel=1e-5)


def test_sac_one_update_logs_these_values_and_steps_actor_and_alpha(draws, regressions):
    agent = _sac()
    b = _batch(seed=2, discount=0.9, frames=5004)  # env step 2502: actor, alpha and targets update
    before = copy.deepcopy(agent)
    draws.clear()
    fit_on(agent, [b])
    assert len(draws) == 2  # the next action, then the actor's action
    logged = agent._last_logged

    with torch.no_grad():
        obs, next_obs = b.obs.float(), b.next_obs.float()
        h, next_h = before.encoder(obs), before.encoder(next_obs)
        next_h_target = before.encoder_target(next_obs)
        target = _sac_target(before, next_h, next_h_target, b.reward, b.discount, draws[0], ALPHA0)
        q1, q2 = _q_pair(before.critic, h, b.action)
    assert len(regressions) == 2
    for _, recorded in regressions:
        torch.testing.assert_close(recorded, target, **TOL64)
    assert logged["train/critic_loss"] == pytest.approx(_twin_mse(q1, q2, target).item(), rel=1e-4)

    # actor: the stepped critic, the actor and alpha before their steps
    actor0 = before.actor
    objective, log_prob = _sac_actor_objective(agent, actor0, h, draws[1], ALPHA0)
    assert logged["train/actor_loss"] == pytest.approx(objective.item(), rel=1e-4, abs=1e-6)
    assert logged["train/entropy"] == pytest.approx(-log_prob.mean().item(), rel=1e-4)
    want = torch.autograd.grad(objective.float(), list(actor0.parameters()))
    for p, w in zip(agent.actor.parameters(), want, strict=True):
        torch.testing.assert_close(p.grad, w, rtol=1e-3, atol=1e-6)
    descent = _inner(_step(actor0, agent.actor), [-w for w in want])  # downhill on the SAC objective
    assert descent > 0, descent

    # temperature: on the actor step's log pi, the gradient alpha (H - H_target) in log alpha
    log_alpha0 = before.log_alpha.detach().clone().requires_grad_(True)
    alpha_objective = _alpha_objective(log_alpha0, log_prob.float(), -float(ACTION_DIM))
    assert logged["train/alpha_loss"] == pytest.approx(alpha_objective.item(), rel=1e-4)
    (want_alpha,) = torch.autograd.grad(alpha_objective, log_alpha0)
    assert agent.log_alpha.grad.item() == pytest.approx(want_alpha.item(), rel=1e-4)
    assert (agent.log_alpha.item() - math.log(ALPHA0)) * want_alpha.item() < 0  # alpha stepped downhill
