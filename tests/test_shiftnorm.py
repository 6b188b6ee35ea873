import hydra
import numpy as np
import pytest
import torch
import torch.nn.functional as F

import shiftnorm.agents.shiftnorm as sn
from shiftnorm.agents.shiftnorm import (
    batchstats_regularizer_eq9,
    momentum_update,
    similarity_loss_eq8,
    total_objective_eq10,
)

from .agent_harness import fit_on, random_batch
from .conftest import TINY, compose_config

SMALL_OBS = (9, 16, 16)


def _agent(agent="shiftnorm", obs_shape=SMALL_OBS, overrides=()):
    cfg = compose_config([f"agent={agent}", *TINY, *overrides])
    return hydra.utils.instantiate(cfg.agent.model, obs_shape=obs_shape, action_shape=(2,))


def test_eq8_is_two_minus_two_cosine_of_normalized_vectors():
    g = torch.Generator().manual_seed(0)
    a, b = torch.randn(5, 128, generator=g), torch.randn(5, 128, generator=g)
    direct = ((F.normalize(a, dim=-1) - F.normalize(b, dim=-1)) ** 2).sum(-1).mean()
    torch.testing.assert_close(similarity_loss_eq8(a, b), direct)
    torch.testing.assert_close(similarity_loss_eq8(a, 3.0 * a), torch.tensor(0.0), atol=1e-6, rtol=0)
    b.requires_grad_(True)
    similarity_loss_eq8(a.requires_grad_(True), b).backward()
    assert b.grad is None and a.grad.abs().sum() > 0  # the momentum side is a fixed target


def test_eq10_combines_the_terms_with_alpha_and_lambda():
    q, r, l_ = torch.tensor(2.0), torch.tensor(10.0), torch.tensor(1.5)
    assert total_objective_eq10(q, r, l_, 0.01, 0.005).item() == pytest.approx(2.0 + 0.1 + 0.0075)
    assert total_objective_eq10(q, None, None, 0.01, 0.005).item() == 2.0


def test_momentum_update_follows_its_formula():
    online, target = torch.nn.BatchNorm1d(3), torch.nn.BatchNorm1d(3)
    with torch.no_grad():
        online.weight.fill_(2.0)
        online.running_mean.fill_(1.0)
    before_w, before_m = target.weight.clone(), target.running_mean.clone()
    momentum_update(target, online, 1e-4)
    torch.testing.assert_close(target.weight, (1 - 1e-4) * before_w + 1e-4 * online.weight)
    torch.testing.assert_close(target.running_mean, (1 - 1e-4) * before_m + 1e-4 * online.running_mean)


def test_eq9_is_zero_at_its_reference_and_its_gradient_reaches_mu_sigma():
    agent = _agent()
    obs = random_batch(SMALL_OBS, 2).obs.float()
    torch.manual_seed(1)
    _, stats = agent.encode_views(obs, with_stats=True)
    loss = agent.batchstats_eq9(obs, stats)
    assert loss.item() > 0
    loss.backward()
    assert agent.aug.mu.grad.abs().sum() > 0 and agent.aug.rho.grad.abs().sum() > 0
    # a reference equal to this batch's shifted statistics: Eq. 9 vanishes
    reference = [(m.detach(), v.detach()) for m, v in stats]
    assert batchstats_regularizer_eq9(stats, reference).item() == pytest.approx(0.0, abs=1e-6)
    # by hand: sum over layers of the two L2 norms
    other = [(m + 0.5, v - 2.0) for m, v in reference]
    expected = len(stats) * (0.5 * 32**0.5 + 2.0 * 32**0.5)
    assert batchstats_regularizer_eq9(stats, other).item() == pytest.approx(expected, rel=1e-5)


def _bn_input_stats_by_hand(encoder, obs):
    """Per conv layer: channel mean and unbiased variance of the BatchNorm input, batch statistics."""
    h = obs / 255.0 - 0.5
    out = []
    for conv, norm in zip(encoder.convs, encoder.norms, strict=True):
        h = torch.relu(conv(h))
        mean, var = h.mean(dim=(0, 2, 3)), h.var(dim=(0, 2, 3))
        out.append((mean, var))
        biased = h.var(dim=(0, 2, 3), unbiased=False)
        h = (h - mean[None, :, None, None]) / torch.sqrt(biased[None, :, None, None] + norm.eps)
        h = h * norm.weight[None, :, None, None] + norm.bias[None, :, None, None]
    return out


def test_eq9_reference_is_a_running_average_of_unshifted_statistics():
    """E(.|X) comes from the unshifted observations, at batchstats_ref_rate, and leaves BatchNorm alone."""
    agent = _agent(overrides=["agent.model.batchstats_ref_rate=0.25"])
    batches = [random_batch(SMALL_OBS, 2, batch_size=8, seed=s) for s in range(2)]
    expected_mean = expected_var = None
    for i, batch in enumerate(batches):
        with torch.no_grad():
            by_hand = _bn_input_stats_by_hand(agent.encoder, batch.obs.float())
        bn_before = [n.running_mean.clone() for n in agent.encoder.norms]
        torch.manual_seed(i)
        _, shifted = agent.encode_views(batch.obs.float(), with_stats=True)
        bn_after_shifted = [n.running_mean.clone() for n in agent.encoder.norms]
        agent.batchstats_eq9(batch.obs.float(), shifted)
        mean = torch.stack([m for m, _ in by_hand])
        var = torch.stack([v for _, v in by_hand])
        if i == 0:  # the first batch initializes the reference
            expected_mean, expected_var = mean, var
        else:
            expected_mean = 0.75 * expected_mean + 0.25 * mean
            expected_var = 0.75 * expected_var + 0.25 * var
        torch.testing.assert_close(agent.batchstats_reference.mean, expected_mean, rtol=1e-4, atol=1e-6)
        torch.testing.assert_close(agent.batchstats_reference.var, expected_var, rtol=1e-4, atol=1e-6)
        # only the shifted forward moved BatchNorm's running statistics, the reference forward did not
        assert not torch.equal(bn_before[0], bn_after_shifted[0])
        for n, after in zip(agent.encoder.norms, bn_after_shifted, strict=True):
            torch.testing.assert_close(n.running_mean, after, rtol=0, atol=0)
    state = agent.state_dict()
    assert {"batchstats_reference.mean", "batchstats_reference.var"} <= set(state)  # checkpointed
    fresh = _agent(overrides=["agent.model.batchstats_ref_rate=0.25"])
    fresh.load_state_dict(state)
    torch.testing.assert_close(fresh.batchstats_reference.mean, agent.batchstats_reference.mean)
    assert bool(fresh.batchstats_reference.initialized)


@pytest.fixture(scope="module")
def cartpole_frames():
    """Real 84x84 frame stacks of cartpole_swingup under random actions (a stationary pool)."""
    from shiftnorm.envs.dmc import DMCPixels

    env = DMCPixels("cartpole_swingup", seed=0)
    rng = np.random.default_rng(0)
    ts, stacks = env.reset(), []
    for _ in range(48):
        ts = env.step(rng.uniform(-1, 1, env.action_shape).astype(np.float32))
        stacks.append(ts.observation)
    return torch.as_tensor(np.stack(stacks))


def test_eq9_in_training_is_near_zero_for_the_identity_shift_and_grows_with_mu(cartpole_frames):
    """Over updates on a stationary stream (the same real frames in a new order each update), R
    measures how far the shift moves each layer's statistics from those of the unshifted frames:
    ~0 at mu = 0 (sigma ~ 0) and growing with |mu|. Even shifts only: the first conv's stride 2 makes
    deeper layers see odd shifts at the other sampling phase, so R is not monotone across odd/even."""
    pool = cartpole_frames
    final_r = {}
    for mu in (0.0, 2.0, 4.0):
        torch.manual_seed(0)
        # the encoder held still (lr ~ 0) so that R shows the shift alone, not the encoder's drift
        agent = _agent("shiftnorm_xstats", obs_shape=(9, 84, 84), overrides=["agent.model.lr=1e-12"])
        with torch.no_grad():
            agent.aug.mu.fill_(mu)
            agent.aug.rho.fill_(-30.0)  # sigma = softplus(-30) ~ 1e-13 px: a fixed shift by mu
        g = torch.Generator().manual_seed(1)
        batches = []
        for step in range(6):
            order = torch.randperm(len(pool), generator=g)
            batch = random_batch((9, 84, 84), 2, batch_size=len(pool), seed=step, frames=step + 1)
            batch.obs, batch.next_obs = pool[order], pool[order]
            batches.append(batch)
        agent.log_every_frames = 1
        fit_on(agent, batches)
        final_r[mu] = agent._last_logged["train/loss_batchstats_eq9"]
    r0, r2, r4 = (final_r[m] for m in (0.0, 2.0, 4.0))
    assert r0 < 0.02 < r2 < r4, final_r
    assert r2 > 10 * r0, final_r


def test_eq9_stats_are_the_bn_inputs_of_each_conv_layer():
    agent = _agent(overrides=["agent.model.num_views=1"])
    obs = random_batch(SMALL_OBS, 2).obs.float()
    torch.manual_seed(0)
    _, stats = agent.encode_views(obs, with_stats=True)
    assert len(stats) == 4 and all(s[0].shape == (32,) for s in stats)
    torch.manual_seed(0)
    x = agent.aug(obs) / 255.0 - 0.5
    first = torch.relu(agent.encoder.convs[0](x))
    torch.testing.assert_close(stats[0][0], first.mean(dim=(0, 2, 3)))
    torch.testing.assert_close(stats[0][1], first.var(dim=(0, 2, 3)))


def test_critic_loss_gradient_wrt_mu_sigma_matches_finite_differences():
    agent = _agent(overrides=["agent.model.num_views=2"]).double()
    batch = random_batch(SMALL_OBS, 2, batch_size=6)
    obs, next_obs = batch.obs.double(), batch.next_obs.double()
    action, reward, discount = batch.action.double(), batch.reward.double(), batch.discount.double()
    with torch.no_grad():
        agent.aug.mu.copy_(torch.tensor([0.37, -0.61], dtype=torch.double))

    torch.manual_seed(5)
    with torch.no_grad():
        next_h, _ = agent.encode_views(next_obs)  # the TD target is held fixed (semi-gradient)

    def eq7(mu, rho):
        with torch.no_grad():
            agent.aug.mu.copy_(mu)
            agent.aug.rho.copy_(rho)
        torch.manual_seed(11)  # the same eps and target noise in every evaluation
        h, _ = agent.encode_views(obs)
        return agent.critic_loss(agent.critic.trunk(h), action, reward, discount, next_h, 0.5)[0]

    mu0, rho0 = agent.aug.mu.detach().clone(), agent.aug.rho.detach().clone()
    agent.zero_grad()
    eq7(mu0, rho0).backward()
    g_mu, g_rho = agent.aug.mu.grad.clone(), agent.aug.rho.grad.clone()
    assert g_mu.abs().min() > 0 and g_rho.abs().min() > 0
    eps = 1e-6
    for i in range(2):
        e = torch.zeros(2, dtype=torch.double)
        e[i] = eps
        fd_mu = (eq7(mu0 + e, rho0) - eq7(mu0 - e, rho0)) / (2 * eps)
        fd_rho = (eq7(mu0, rho0 + e) - eq7(mu0, rho0 - e)) / (2 * eps)
        assert g_mu[i].item() == pytest.approx(fd_mu.item(), rel=1e-3)
        assert g_rho[i].item() == pytest.approx(fd_rho.item(), rel=1e-3)


def test_acting_uses_the_mean_shift_and_running_statistics():
    agent = _agent()
    with torch.no_grad():
        agent.aug.mu.copy_(torch.tensor([1.0, -2.0]))
    obs = np.random.default_rng(0).integers(0, 256, SMALL_OBS, dtype=np.uint8)
    a1, a2 = agent.act(obs, 10**6, True), agent.act(obs, 10**6, True)
    np.testing.assert_array_equal(a1, a2)  # sigma = 0: no shift noise when acting
    agent.eval()
    x = torch.as_tensor(obs).float().unsqueeze(0)
    expected = agent.actor(agent.encoder(agent.aug.mean_shift(x)))[0].detach().numpy()
    np.testing.assert_allclose(a1, expected, rtol=1e-5, atol=1e-6)
    unshifted = agent.actor(agent.encoder(x))[0].detach().numpy()
    assert not np.allclose(a1, unshifted)
    assert agent.training is False  # act restores the mode it found


@pytest.mark.parametrize(
    ("agent_name", "eq8", "eq9"),
    [
        ("shiftnorm_critic", False, False),
        ("shiftnorm_xstats", False, True),
        ("shiftnorm_hdist", True, False),
        ("shiftnorm", True, True),
    ],
)
def test_each_ablation_computes_exactly_its_terms(agent_name, eq8, eq9, monkeypatch):
    calls = {"eq8": 0, "eq9": 0}
    for key, name in [("eq8", "similarity_loss_eq8"), ("eq9", "batchstats_regularizer_eq9")]:
        original = getattr(sn, name)

        def counting(*args, _key=key, _original=original):
            calls[_key] += 1
            return _original(*args)

        monkeypatch.setattr(sn, name, counting)
    agent = _agent(agent_name, obs_shape=(9, 84, 84))
    assert hasattr(agent, "momentum_encoder") == eq8 and hasattr(agent, "projector") == eq8
    mu0, rho0 = agent.aug.mu.detach().clone(), agent.aug.rho.detach().clone()
    trainer = fit_on(agent, [random_batch((9, 84, 84), 2, seed=s) for s in range(2)])
    assert trainer.global_step == 2 * 4  # encoder, critic(+projector), shift, actor per update
    assert calls == {"eq8": 2 * eq8, "eq9": 2 * eq9}
    logged = set(agent._sums) | set(agent._last_logged)
    assert ("train/loss_similarity_eq8" in logged) == eq8
    assert ("train/loss_batchstats_eq9" in logged) == eq9
    assert {
        "train/loss_critic_eq7",
        "train/loss_total_eq10",
        "aug/mu_x",
        "aug/sigma_y",
        "aug/grad_norm_mu",
    } <= logged
    assert not torch.equal(agent.aug.mu.detach(), mu0) and not torch.equal(agent.aug.rho.detach(), rho0)


def test_batchstats_gradient_moves_only_the_shift_by_default():
    """With Eq. 9 alone on top of a zero-weight critic loss, the encoder gets no Eq. 9 gradient."""
    agent = _agent("shiftnorm_xstats", obs_shape=(9, 84, 84))
    batch = random_batch((9, 84, 84), 2)
    torch.manual_seed(0)
    h, stats = agent.encode_views(batch.obs.float(), with_stats=True)
    r = agent.batchstats_eq9(batch.obs.float(), stats)
    grads = torch.autograd.grad(r, [agent.aug.mu, agent.encoder.convs[0].weight], allow_unused=True)
    assert grads[0].abs().sum() > 0 and grads[1].abs().sum() > 0  # R depends on both...
    # ...but the update applies it to mu, sigma only: one update with the critic term zeroed
    agent.critic_loss = lambda features, *a: (0.0 * features.sum(), {})
    w0 = agent.encoder.convs[0].weight.detach().clone()
    fit_on(agent, [batch])
    torch.testing.assert_close(agent.encoder.convs[0].weight.detach(), w0)


@pytest.mark.parametrize("view_mixing", ["per_view_norm", "features"])
def test_trunk_batchnorm_sees_what_the_view_mixing_says(view_mixing):
    """per_view_norm: the trunk's BatchNorm normalizes single views (as acting feeds it), the views are
    averaged after it; features: it normalizes the view-averaged encoder features."""
    agent = _agent(overrides=[f"agent.model.view_mixing={view_mixing}", "agent.model.num_views=2"])
    obs = random_batch(SMALL_OBS, 2, batch_size=6).obs.float()
    torch.manual_seed(0)
    with torch.no_grad():
        h, _ = agent.encode_views(obs)
    assert h.shape == (2, 6, agent.encoder.repr_dim)  # every view's features reach the trunks
    trunk = agent.actor.trunk
    linear, norm = trunk[0], trunk[1]
    norm.momentum = 1.0  # running statistics := this batch's (unbiased) statistics
    with torch.no_grad():
        out = trunk(h)
        per_view = torch.stack([linear(h[k]) for k in range(2)])  # (K, B, F) by hand
        if view_mixing == "per_view_norm":
            seen = per_view.reshape(12, -1)
            mean, var = seen.mean(0), seen.var(0, unbiased=False)
            normed = (per_view - mean) / torch.sqrt(var + norm.eps) * norm.weight + norm.bias
            expected = torch.tanh(normed.mean(0))
        else:
            seen = per_view.mean(0)
            mean, var = seen.mean(0), seen.var(0, unbiased=False)
            expected = torch.tanh((seen - mean) / torch.sqrt(var + norm.eps) * norm.weight + norm.bias)
    torch.testing.assert_close(norm.running_var, seen.var(0, unbiased=True), rtol=1e-4, atol=1e-6)
    torch.testing.assert_close(out, expected, rtol=1e-4, atol=1e-5)


def test_sgd_shift_optimizer_takes_the_plain_step_and_drift_is_logged():
    """aug_optimizer=sgd: mu <- mu - lr * dJ/dmu (Algorithm 2 lines 24-25); adam would move each
    component by ~lr regardless of the gradient's size. aug/*_drift: distance from (mu_0, sigma_0)."""
    agent = _agent(obs_shape=(9, 84, 84), overrides=["agent.model.aug_lr=0.5"])
    assert isinstance(agent.configure_optimizers()[2], torch.optim.SGD)
    mu0, rho0 = agent.aug.mu.detach().clone(), agent.aug.rho.detach().clone()
    agent.log_every_frames = 1
    fit_on(agent, [random_batch((9, 84, 84), 2)])
    grad_mu, grad_rho = agent.aug.mu.grad, agent.aug.rho.grad  # the update's gradients, kept after it
    torch.testing.assert_close(agent.aug.mu.detach(), mu0 - 0.5 * grad_mu)
    torch.testing.assert_close(agent.aug.rho.detach(), rho0 - 0.5 * grad_rho)
    logged = agent._last_logged
    mu_init, sigma_init = agent.hparams.mu_init, agent.hparams.sigma_init
    assert logged["aug/mu_drift"] == pytest.approx(float((agent.aug.mu.detach() - mu_init).norm()), rel=1e-5)
    sigma = F.softplus(agent.aug.rho.detach())
    assert logged["aug/sigma_drift"] == pytest.approx(float((sigma - sigma_init).norm()), rel=1e-5)
    adam = _agent(overrides=["agent.model.aug_optimizer=adam"])
    assert isinstance(adam.configure_optimizers()[2], torch.optim.Adam)
