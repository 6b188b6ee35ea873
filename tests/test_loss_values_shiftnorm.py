"""Loss values of ShiftNorm and its ablations: Eqs. 7-10 of a real update against the update written out.

The expected values use the agents' sub-networks only as black boxes (the convs, the trunks' Linear
layers, the Q heads, the policy MLP, the projector) and write out by hand what ShiftNorm adds: the
shift delta = clamp(mu + softplus(rho) * eps), every BatchNorm on batch statistics, the per_view_norm
mixing of the K views, the n-step clipped double-Q target, BYOL's 2 - 2 cos, the per-layer statistics
of Eq. 9 and their running reference, Eq. 10's weights, and the gradients and steps they imply. The
agents' loss helpers are only ever the code under test. The randomness is the agents' own and is not
altered: the shift's eps is regenerated from the RNG state recorded as ``LearnableShift.sample_shifts``
starts, and the action noise is recorded from ``torch.randn_like``.
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass, replace

import hydra
import pytest
import torch
import torch.nn.functional as F
from omegaconf import DictConfig
from torch import nn

from shiftnorm.agents.shiftnorm import (
    ShiftNorm,
    batchstats_regularizer_eq9,
    similarity_loss_eq8,
    total_objective_eq10,
)
from shiftnorm.aug.learnable_shift import LearnableShift
from shiftnorm.aug.random_shift import shift_by_pixels
from shiftnorm.data.batch import Batch

from .agent_harness import fit_on, random_batch
from .conftest import compose_config
from .test_loss_values import (
    STDDEV_CLIP,
    _assert_noise_spans_the_clip,
    _clipped_noise_action,
    _inner,
    _perturb,
    _step,
    _twin_mse,
    record_randn_like,
)

OBS = (9, 20, 20)  # the conv encoder gives 32 x 3 x 3 features
ACTION_DIM = 2
BATCH = 16
K = 2  # shifted views per observation (the config's num_views)
GAMMA, NSTEP = 0.99, 3
SCHEDULE = {"init": 1.0, "final": 0.2, "duration_steps": 10_000}  # stddev 0.6 at env step 5000
TOL = {"rtol": 1e-5, "atol": 1e-6}
GRAD_TOL = {"rtol": 1e-4, "atol": 1e-7}
# agent config -> (Eq. 8 on, Eq. 9 on): F.5's four versions
TERMS = {
    "shiftnorm": (True, True),
    "shiftnorm_critic": (False, False),
    "shiftnorm_xstats": (False, True),
    "shiftnorm_hdist": (True, False),
}


# --- recording (never altering) what the update draws and regresses on -----------------------------
@dataclass
class ShiftDraw:
    eps: torch.Tensor  # the N(0, I) draw inside sample_shifts, regenerated from the recorded RNG state
    delta: torch.Tensor  # the shifts sample_shifts returned


def _record_shifts(mp: pytest.MonkeyPatch) -> list[ShiftDraw]:
    seen: list[ShiftDraw] = []
    original = LearnableShift.sample_shifts

    def recording(self, n, device=None):
        state = torch.get_rng_state()
        out = original(self, n, device)
        replay = torch.Generator()
        replay.set_state(state)  # the same draw again, from a private generator
        seen.append(ShiftDraw(torch.randn(n, 2, generator=replay), out.detach().clone()))
        return out

    mp.setattr(LearnableShift, "sample_shifts", recording)
    return seen


def _record_actor_features(mp: pytest.MonkeyPatch) -> list[torch.Tensor]:
    """The detached features the actor's step is given (the update's own, not recomputed)."""
    seen: list[torch.Tensor] = []
    original = ShiftNorm.update_actor

    def recording(self, h, stddev):
        seen.append(h.detach().clone())
        return original(self, h, stddev)

    mp.setattr(ShiftNorm, "update_actor", recording)
    return seen


def _record_regressions(mp: pytest.MonkeyPatch) -> list[torch.Tensor]:
    """The TD target of every F.mse_loss call: what the critic really regresses on."""
    seen: list[torch.Tensor] = []
    original = F.mse_loss

    def recording(input, target, *args, **kwargs):  # F.mse_loss's own argument name
        seen.append(target.detach().clone())
        return original(input, target, *args, **kwargs)

    mp.setattr(F, "mse_loss", recording)
    return seen


# --- fixed agents and batches ---------------------------------------------------------------------
def _config(name: str) -> DictConfig:
    """The agent's model config as conf/ composes it, with tiny networks and a mid-schedule stddev."""
    cfg = compose_config(
        [
            f"agent={name}",
            "agent.model.hidden_dim=32",
            "agent.model.feature_dim=16",
            "agent.model.num_expl_steps=0",
            f"task.stddev_schedule.init={SCHEDULE['init']}",
            f"task.stddev_schedule.final={SCHEDULE['final']}",
            f"task.stddev_schedule.duration_steps={SCHEDULE['duration_steps']}",
        ]
    )
    return cfg.agent.model


def _agent(name: str) -> tuple[ShiftNorm, DictConfig]:
    cfg = _config(name)
    torch.manual_seed(0)
    agent = hydra.utils.instantiate(cfg, obs_shape=OBS, action_shape=(ACTION_DIM,))
    with torch.no_grad():  # mean actions spread toward +-1 so the (-1, 1) clamp is exercised too
        agent.actor.policy[-1].weight.mul_(8.0)
    # target and momentum copies moved off their online networks: equal weights could not tell them apart
    _perturb(agent.critic_target, seed=1)
    if TERMS[name][0]:
        for seed, net in enumerate([agent.momentum_encoder, agent.momentum_trunk, agent.momentum_projector]):
            _perturb(net, seed=2 + seed)
    return agent, cfg


def _batch(seed: int, darker: bool = False) -> Batch:
    """A replay batch with gamma^n per sample and one terminal; ``darker`` halves the pixels, a batch
    whose layer statistics differ from a plain one's."""
    b = random_batch(OBS, ACTION_DIM, batch_size=BATCH, seed=seed, frames=10_000)
    d = torch.full((BATCH, 1), GAMMA**NSTEP)
    d[3] = 0.0
    obs = b.obs // 2 if darker else b.obs
    return replace(b, obs=obs, reward=b.reward * 2 - 0.5, discount=d)


def _stddev(env_steps: int) -> float:
    mix = min(env_steps / SCHEDULE["duration_steps"], 1.0)
    return SCHEDULE["init"] + mix * (SCHEDULE["final"] - SCHEDULE["init"])


# --- ShiftNorm's networks and losses written out ----------------------------------------------------
def _softplus(rho: torch.Tensor) -> torch.Tensor:
    return torch.log1p(torch.exp(rho))


def _shifted_views(obs, mu, sigma, eps, pad) -> torch.Tensor:
    """K copies of the batch (view-major), image i shifted by clamp(mu + sigma * eps_i, +-pad)."""
    return shift_by_pixels(torch.cat([obs] * K), (mu + sigma * eps).clamp(-pad, pad), pad)


def _batch_norm(x: torch.Tensor, norm: nn.Module) -> torch.Tensor:
    """BatchNorm on batch statistics: per channel over every other dim, biased variance, then affine."""
    dims = (0, 2, 3) if x.dim() == 4 else (0,)
    shape = (1, -1, 1, 1) if x.dim() == 4 else (1, -1)
    mean = x.mean(dims, keepdim=True)
    var = ((x - mean) ** 2).mean(dims, keepdim=True)
    return (x - mean) / torch.sqrt(var + norm.eps) * norm.weight.view(shape) + norm.bias.view(shape)


def _encode(encoder: nn.Module, images: torch.Tensor):
    """conv -> ReLU -> BatchNorm per layer; also each BatchNorm input's channel mean and unbiased var."""
    x = images / 255.0 - 0.5
    stats = []
    for conv, norm in zip(encoder.convs, encoder.norms, strict=True):
        x = torch.relu(conv(x))
        n = x.numel() // x.shape[1]
        mean = x.mean((0, 2, 3))
        stats.append((mean, ((x - mean.view(1, -1, 1, 1)) ** 2).sum((0, 2, 3)) / (n - 1)))
        x = _batch_norm(x, norm)
    return x.flatten(1), stats


def _encode_views(encoder: nn.Module, views: torch.Tensor):
    flat, stats = _encode(encoder, views)
    return flat.view(K, -1, flat.shape[-1]), stats


def _trunk(trunk: nn.Module, h: torch.Tensor) -> torch.Tensor:
    """per_view_norm: Linear, BatchNorm over all K*B rows, mean over the K views, tanh. (B, R): no mix."""
    linear, norm = trunk[0], trunk[1]
    if h.dim() == 2:
        return torch.tanh(_batch_norm(linear(h), norm))
    views, batch = h.shape[:2]
    z = _batch_norm(linear(h.reshape(views * batch, -1)), norm)
    return torch.tanh(z.view(views, batch, -1).mean(0))


def _heads(critic: nn.Module, features: torch.Tensor, action: torch.Tensor):
    x = torch.cat([features, action], dim=-1)
    return critic.q1(x), critic.q2(x)


def _mean_action(actor: nn.Module, h: torch.Tensor) -> torch.Tensor:
    return torch.tanh(actor.policy(_trunk(actor.trunk, h)))


def _cos_loss(online: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Eq. 8: mean over the batch of 2 - 2 <o, t> / (|o| |t|), the target a constant."""
    target = target.detach()
    cos = (online * target).sum(-1) / (online.norm(dim=-1) * target.norm(dim=-1))
    return (2 - 2 * cos).mean()


def _momentum_projection(net: ShiftNorm, obs: torch.Tensor) -> torch.Tensor:
    """f~(g~(x)) on the UNSHIFTED observations, momentum encoder, trunk and projector."""
    with torch.no_grad():
        flat, _ = _encode(net.momentum_encoder, obs)
        return net.momentum_projector(_trunk(net.momentum_trunk, flat))


def _stats_distance(shifted, reference) -> torch.Tensor:
    """Eq. 9: sum over layers of the L2 distances of the channel means and of the channel variances."""
    total = torch.zeros(())
    for (mean, var), (ref_mean, ref_var) in zip(shifted, reference, strict=True):
        total = total + ((mean - ref_mean) ** 2).sum().sqrt() + ((var - ref_var) ** 2).sum().sqrt()
    return total


def _unshifted_stats(net: ShiftNorm, obs: torch.Tensor):
    with torch.no_grad():
        return _encode(net.encoder, obs)[1]


def _td_target(net: ShiftNorm, b, next_eps, noise, stddev: float) -> torch.Tensor:
    """r + gamma^n min(Q1', Q2') of the target critic on the mixed next views, clipped-noise next action."""
    with torch.no_grad():
        sigma = _softplus(net.aug.rho)
        next_views = _shifted_views(b.next_obs.float(), net.aug.mu, sigma, next_eps, net.aug.pad)
        next_h, _ = _encode_views(net.encoder, next_views)
        next_action = _clipped_noise_action(_mean_action(net.actor, next_h), noise, stddev)
        t1, t2 = _heads(net.critic_target, _trunk(net.critic_target.trunk, next_h), next_action)
        return b.reward + b.discount * torch.minimum(t1, t2)


def _actor_objective(actor: nn.Module, critic: nn.Module, h, noise, stddev: float) -> torch.Tensor:
    """The DPG loss -mean(min(Q1, Q2)) at the clipped-noise action of the mixed features."""
    action = _clipped_noise_action(_mean_action(actor, h), noise, stddev)
    q1, q2 = _heads(critic, _trunk(critic.trunk, h), action)
    return -torch.minimum(q1, q2).mean()


def _eq10(terms: dict[str, torch.Tensor], alpha: float, lam: float, eq9: bool = True) -> torch.Tensor:
    total = terms["eq7"]
    if eq9 and "eq9" in terms:
        total = total + alpha * terms["eq9"]
    if "eq8" in terms:
        total = total + lam * terms["eq8"]
    return total


# --- one real update, recorded ----------------------------------------------------------------------
@dataclass
class Update:
    name: str
    cfg: DictConfig
    before: ShiftNorm  # the networks as the update found them
    after: ShiftNorm
    batch: Batch
    shifts: list[ShiftDraw]  # obs views, then next_obs views
    noise: list[torch.Tensor]  # next-action noise, then actor noise
    targets: list[torch.Tensor]
    logged: dict[str, float]
    actor_h: torch.Tensor  # the features the actor's step was given

    @property
    def eq8(self) -> bool:
        return TERMS[self.name][0]

    @property
    def eq9(self) -> bool:
        return TERMS[self.name][1]


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    """The hand computations reorder sums with heavy cancellation (BatchNorm, conv biases); with
    several intra-op threads the reductions' order varies between the two sides by more than the
    tolerances, so both run single-threaded."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _update_scope(fixture_name: str, config: pytest.Config) -> str:
    """One update per ablation for the whole module, except under `make mutation`: mutmut credits
    the calls made in a shared fixture to the first test that requested it, and then runs only that
    test against a mutant there, so there every test recomputes its own update."""
    return "function" if os.environ.get("SHIFTNORM_MUTATION") else "module"


@pytest.fixture(scope=_update_scope, params=list(TERMS))
def update(request, one_thread) -> Update:
    agent, cfg = _agent(request.param)
    b = _batch(seed=2)
    before = copy.deepcopy(agent)
    with pytest.MonkeyPatch.context() as mp:
        shifts, noise, targets = _record_shifts(mp), record_randn_like(mp), _record_regressions(mp)
        actor_h = _record_actor_features(mp)
        fit_on(agent, [b])
    logged = agent._last_logged
    return Update(request.param, cfg, before, agent, b, shifts, noise, targets, logged, actor_h[0])


@dataclass
class Hand:
    terms: dict[str, torch.Tensor]  # eq7 and the ablation's other terms, with graphs to mu, rho, weights
    target: torch.Tensor
    q1: torch.Tensor
    h: torch.Tensor  # (K, B, repr_dim) features of the shifted views
    sigma: torch.Tensor  # softplus(rho), in the graph: dJ/dsigma is taken at it


def _hand(u: Update) -> Hand:
    """The update's losses, from the pre-update networks and the recorded draws."""
    net, b, stddev = u.before, u.batch, _stddev(u.batch.env_steps)
    obs = b.obs.float()
    sigma = _softplus(net.aug.rho)
    views = _shifted_views(obs, net.aug.mu, sigma, u.shifts[0].eps, net.aug.pad)
    h, stats = _encode_views(net.encoder, views)
    target = _td_target(net, b, u.shifts[1].eps, u.noise[0], stddev)
    features = _trunk(net.critic.trunk, h)
    q1, q2 = _heads(net.critic, features, b.action)
    terms = {"eq7": _twin_mse(q1, q2, target)}
    if u.eq8:
        terms["eq8"] = _cos_loss(net.projector(features), _momentum_projection(net, obs))
    if u.eq9:  # one update: the first batch initializes the reference E(.|X)
        terms["eq9"] = _stats_distance(stats, _unshifted_stats(net, obs))
    return Hand(terms, target, q1, h, sigma)


# --- tests --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(TERMS))
def test_config_has_table3_weights_and_each_ablation_its_terms(name):
    cfg = _config(name)
    assert (cfg.alpha, cfg.lam) == (0.01, 0.005)  # Table 3
    assert (cfg.use_similarity_eq8, cfg.use_batchstats_eq9) == TERMS[name]
    assert cfg.num_views == K and cfg.view_mixing == "per_view_norm" and cfg.aug_optimizer == "sgd"
    assert cfg.batchstats_grad_to_encoder is False and cfg.similarity_predictor is False
    assert cfg.stddev_clip == STDDEV_CLIP
    agent, _ = _agent(name)
    assert (agent.alpha, agent.lam, agent.num_views) == (0.01, 0.005, K)


def test_update_shifts_are_mu_plus_softplus_rho_times_eps(update):
    assert [s.delta.shape for s in update.shifts] == [(K * BATCH, 2)] * 2  # obs views, next_obs views
    aug = update.before.aug
    for draw in update.shifts:
        expected = (aug.mu + _softplus(aug.rho) * draw.eps).clamp(-aug.pad, aug.pad)
        torch.testing.assert_close(draw.delta, expected.detach(), **TOL)
        assert (draw.delta.abs() == aug.pad).any() and (draw.delta.abs() < aug.pad).any()  # clamp in play
    sigma = _softplus(update.after.aug.rho.detach())
    assert update.logged["aug/sigma_x"] == pytest.approx(sigma[0].item(), rel=1e-6)


def test_update_eq7_td_target_and_critic_loss_on_mixed_views(update):
    hand = _hand(update)
    assert len(update.noise) == 2  # next-action noise, then the actor's
    _assert_noise_spans_the_clip(update.noise[0], _stddev(update.batch.env_steps))
    assert len(update.targets) == 2  # twin MSE
    for recorded in update.targets:
        torch.testing.assert_close(recorded, hand.target, **TOL)
    eq7 = hand.terms["eq7"].item()
    assert update.logged["train/loss_critic_eq7"] == pytest.approx(eq7, rel=1e-5)
    assert update.logged["train/critic_loss"] == pytest.approx(eq7, rel=1e-5)
    assert update.logged["train/critic_target_q"] == pytest.approx(hand.target.mean().item(), rel=1e-5)
    assert update.logged["train/critic_q"] == pytest.approx(hand.q1.mean().item(), rel=1e-5, abs=1e-6)


def test_update_eq8_is_two_minus_two_cos_against_momentum_nets_on_unshifted_obs(update):
    key = "train/loss_similarity_eq8"
    if not update.eq8:
        assert key not in update.logged
        return
    hand = _hand(update)
    eq8 = hand.terms["eq8"].item()
    assert update.logged[key] == pytest.approx(eq8, rel=1e-5)
    assert eq8 > 0.05  # far from 0: the momentum nets differ from the online ones


def test_update_eq9_compares_shifted_stats_with_the_unshifted_reference(update):
    key = "train/loss_batchstats_eq9"
    if not update.eq9:
        assert key not in update.logged
        return
    eq9 = _hand(update).terms["eq9"].item()
    assert update.logged[key] == pytest.approx(eq9, rel=1e-5)
    assert eq9 > 0.01


def test_update_eq10_total_has_exactly_its_terms_with_alpha_and_lambda(update):
    hand = _hand(update)
    alpha, lam = update.cfg.alpha, update.cfg.lam
    total = _eq10(hand.terms, alpha, lam).item()
    assert update.logged["train/loss_total_eq10"] == pytest.approx(total, rel=1e-6)
    if update.eq8 and update.eq9:  # the weights swapped give a total this test tells apart
        assert abs(_eq10(hand.terms, lam, alpha).item() - total) > 1e-4 * abs(total)


def test_update_shift_takes_the_sgd_step_on_dj_dmu_including_alpha_eq9(update):
    """mu <- mu - aug_lr * dJ/dmu, J = Eq. 7 + alpha Eq. 9 + lambda Eq. 8 (Algorithm 2 lines 24-25)."""
    hand = _hand(update)
    aug0, aug = update.before.aug, update.after.aug
    total = _eq10(hand.terms, update.cfg.alpha, update.cfg.lam)
    g_mu, g_rho, g_sigma = torch.autograd.grad(total, [aug0.mu, aug0.rho, hand.sigma], retain_graph=True)
    torch.testing.assert_close(aug.mu.grad, g_mu, **GRAD_TOL)
    torch.testing.assert_close(aug.rho.grad, g_rho, **GRAD_TOL)
    lr = update.cfg.aug_lr
    assert lr == 2e-6 and torch.equal(aug0.mu.detach(), torch.zeros(2))  # mu0 = 0: the step is exact
    torch.testing.assert_close(aug.mu.detach(), -lr * g_mu, rtol=1e-4, atol=1e-12)
    torch.testing.assert_close(aug.rho.detach(), aug0.rho.detach() - lr * g_rho, rtol=0, atol=5e-7)
    assert g_mu.abs().min() > 1e-3 and ((g_mu.abs() - 1).abs() > 0.05).all()  # Adam's ~lr*sign(g) differs
    assert update.logged["aug/grad_norm_mu"] == pytest.approx(g_mu.norm().item(), rel=1e-4)
    assert update.logged["aug/grad_norm_sigma"] == pytest.approx(g_sigma.norm().item(), rel=1e-4)
    if update.eq9:  # Eq. 9's share of dJ/dmu (about 1%) is ten times the tolerance or more
        (g_mu_no9,) = torch.autograd.grad(_eq10(hand.terms, update.cfg.alpha, update.cfg.lam, False), aug0.mu)
        assert ((g_mu_no9 - g_mu).abs() > 10 * GRAD_TOL["rtol"] * g_mu.abs()).all()


def test_update_encoder_gradient_leaves_out_eq9(update):
    """batchstats_grad_to_encoder false: the encoder descends Eq. 7 + lambda Eq. 8 only."""
    hand = _hand(update)
    params = list(update.before.encoder.parameters())
    without9 = torch.autograd.grad(
        _eq10(hand.terms, update.cfg.alpha, update.cfg.lam, False), params, retain_graph=True
    )
    for p, w in zip(update.after.encoder.parameters(), without9, strict=True):
        torch.testing.assert_close(p.grad, w, **GRAD_TOL)
    if update.eq9:  # with Eq. 9's gradient the first conv's would differ well beyond the tolerance
        (with9,) = torch.autograd.grad(_eq10(hand.terms, update.cfg.alpha, update.cfg.lam), params[0])
        assert (with9 - without9[0]).norm() > 1e-2 * without9[0].norm()


def test_update_actor_loss_value_gradient_and_dpg_sign(update):
    """-mean(min(Q1, Q2)) of the stepped critic at the pre-step actor's clipped-noise action, on the
    detached mixed features; the step ascends E[min(Q1, Q2)].

    The objective is taken at the features the update handed the actor, which must be the hand
    computation's to float rounding. Not at the hand features themselves: on an AVX2-only CPU they
    differed by <= 5e-6 and this batch's actor gradient then moved by 2% (a kink of the objective),
    while at the update's own features it agreed bit for bit."""
    hand = _hand(update)
    stddev = _stddev(update.batch.env_steps)
    _assert_noise_spans_the_clip(update.noise[1], stddev)
    torch.testing.assert_close(update.actor_h, hand.h.detach(), rtol=1e-4, atol=1e-5)
    actor0 = update.before.actor
    objective = _actor_objective(actor0, update.after.critic, update.actor_h, update.noise[1], stddev)
    assert update.logged["train/actor_loss"] == pytest.approx(objective.item(), rel=1e-5)
    want = torch.autograd.grad(objective, list(actor0.parameters()))
    for p, w in zip(update.after.actor.parameters(), want, strict=True):
        torch.testing.assert_close(p.grad, w, **GRAD_TOL)
    ascent = _inner(_step(actor0, update.after.actor), [-w for w in want])
    assert ascent > 0, ascent


@pytest.mark.parametrize("name", ["shiftnorm", "shiftnorm_xstats"])
def test_eq9_reference_is_the_running_average_of_unshifted_stats(name, monkeypatch):
    """Second batch: E(.|X) = (1 - rate) * stats(x_1) + rate * stats(x_2), x the unshifted obs."""
    agent, cfg = _agent(name)
    shifts = _record_shifts(monkeypatch)
    first, second = _batch(seed=0), _batch(seed=1, darker=True)
    agent.shift_objective_eq10(first, 0.5)
    _, losses, _, _ = agent.shift_objective_eq10(second, 0.5)
    rate = cfg.batchstats_ref_rate
    obs1, obs2 = first.obs.float(), second.obs.float()
    stats1, stats2 = _unshifted_stats(agent, obs1), _unshifted_stats(agent, obs2)
    running = [
        ((1 - rate) * m1 + rate * m2, (1 - rate) * v1 + rate * v2)
        for (m1, v1), (m2, v2) in zip(stats1, stats2, strict=True)
    ]
    with torch.no_grad():
        sigma = _softplus(agent.aug.rho)
        views = _shifted_views(obs2, agent.aug.mu, sigma, shifts[2].eps, agent.aug.pad)
        shifted = _encode(agent.encoder, views)[1]
        expected = _stats_distance(shifted, running)
        first_only = _stats_distance(shifted, stats1)
    torch.testing.assert_close(losses["eq9"].detach(), expected, **TOL)
    assert abs(first_only - expected) > 100 * (TOL["atol"] + TOL["rtol"] * expected)  # rate matters


# --- Eqs. 8-10 as functions, on values written out here ---------------------------------------------
def test_eq8_is_two_minus_two_cosine_per_row_averaged():
    online = torch.tensor([[3.0, 4.0, 0.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    target = torch.tensor([[4.0, 3.0, 0.0], [-2.0, 0.0, 0.0], [0.0, 0.0, 5.0]])
    # cosines 24/25, -1, 0  ->  2 - 2 cos = 0.08, 4, 2
    assert similarity_loss_eq8(online, target).item() == pytest.approx((0.08 + 4.0 + 2.0) / 3, rel=1e-6)


def test_eq9_sums_both_norms_over_layers_and_refuses_a_layer_count_mismatch():
    t = torch.tensor
    shifted = [(t([1.0, 2.0]), t([1.0, 1.0])), (t([0.0, 0.0]), t([4.0, 1.0]))]
    reference = [(t([4.0, 6.0]), t([1.0, 1.0])), (t([0.0, 0.0]), t([1.0, 5.0]))]
    # layer 1: ||(-3, -4)|| + 0 = 5; layer 2: 0 + ||(3, -4)|| = 5
    assert batchstats_regularizer_eq9(shifted, reference).item() == pytest.approx(10.0)
    with pytest.raises(ValueError):
        batchstats_regularizer_eq9(shifted, reference[:1])


def test_eq10_adds_alpha_eq9_and_lambda_eq8_and_skips_switched_off_terms():
    eq7, eq9, eq8 = torch.tensor(1.0), torch.tensor(10.0), torch.tensor(100.0)
    assert total_objective_eq10(eq7, eq9, eq8, 0.01, 0.005).item() == pytest.approx(1.0 + 0.1 + 0.5)
    assert total_objective_eq10(eq7, None, eq8, 0.01, 0.005).item() == pytest.approx(1.5)
    assert total_objective_eq10(eq7, eq9, None, 0.01, 0.005).item() == pytest.approx(1.1)
    assert total_objective_eq10(eq7, None, None, 0.01, 0.005).item() == pytest.approx(1.0)
