"""What the loss-value tests take for granted: each network's optimizer and learning rate, target
networks that are separate frozen copies, the update periods, the exploration phase and the shift's
initial values reaching the module. Each test kills mutants that the value tests let through
(docs/testing.md): with these wrong, every loss value of one update is still right.
"""

from __future__ import annotations

from dataclasses import replace

import hydra
import numpy as np
import pytest
import torch
from torch import nn
from torch.optim.optimizer import register_optimizer_step_pre_hook

from shiftnorm.agents.drqv2 import DrQV2
from shiftnorm.agents.sac import SAC

from .agent_harness import fit_on, random_batch
from .conftest import compose_config

OBS = (9, 20, 20)
ACTION_DIM = 2
LR = 3e-4  # not Adam's default 1e-3, so a dropped lr= shows
ALPHA_LR, ALPHA_BETAS = 2e-3, (0.5, 0.999)  # SAC-AE's temperature optimizer (not Adam's betas)


def _drqv2_kwargs(num_expl_steps: int = 0) -> dict:
    return dict(
        obs_shape=OBS,
        action_shape=(ACTION_DIM,),
        lr=LR,
        feature_dim=16,
        hidden_dim=32,
        critic_target_tau=0.01,
        stddev_schedule={"init": 0.05, "final": 0.05, "duration_steps": 100},
        stddev_clip=0.3,
        num_expl_steps=num_expl_steps,
        shift_pad=4,
    )


def _drqv2(num_expl_steps: int = 0) -> DrQV2:
    torch.manual_seed(0)
    return DrQV2(**_drqv2_kwargs(num_expl_steps))


def _sac(num_expl_steps: int = 0, target_entropy: float | None = None, period: int = 2) -> SAC:
    torch.manual_seed(0)
    return SAC(
        obs_shape=OBS,
        action_shape=(ACTION_DIM,),
        lr=LR,
        feature_dim=16,
        hidden_dim=32,
        critic_target_tau=0.01,
        encoder_target_tau=0.05,
        critic_target_update_every_steps=period,
        actor_update_every_steps=2,
        init_temperature=0.1,
        alpha_lr=ALPHA_LR,
        alpha_betas=ALPHA_BETAS,
        log_std_bounds=(-10.0, 2.0),
        target_entropy=target_entropy,
        num_expl_steps=num_expl_steps,
    )


def _shiftnorm(*overrides: str):
    cfg = compose_config(
        [
            "agent=shiftnorm",
            "agent.model.hidden_dim=32",
            "agent.model.feature_dim=16",
            f"agent.model.lr={LR}",
            *overrides,
        ]
    ).agent.model
    torch.manual_seed(0)
    return hydra.utils.instantiate(cfg, obs_shape=OBS, action_shape=(ACTION_DIM,)), cfg


def _ids(params) -> set[int]:
    return {id(p) for p in params}


# --- target and momentum networks --------------------------------------------------------------------
def _target_pairs(name: str) -> list[tuple[nn.Module, nn.Module]]:
    if name == "drqv2":
        a = _drqv2()
        return [(a.critic_target, a.critic)]
    if name == "sac":
        a = _sac()
        return [(a.critic_target, a.critic), (a.encoder_target, a.encoder)]
    a, _ = _shiftnorm()
    return [
        (a.critic_target, a.critic),
        (a.momentum_encoder, a.encoder),
        (a.momentum_trunk, a.critic.trunk),
        (a.momentum_projector, a.projector),
    ]


@pytest.mark.parametrize("name", ["drqv2", "sac", "shiftnorm"])
def test_target_networks_start_equal_but_are_separate_frozen_copies(name):
    """A shallow copy would share the online parameters (the target would move with every step), and
    trainable targets would collect gradients from the TD target and the similarity term."""
    pairs = _target_pairs(name)
    for target, online in pairs:
        t_params, o_params = list(target.parameters()), list(online.parameters())
        assert len(t_params) == len(o_params) > 0
        for t, o in zip(t_params, o_params, strict=True):
            assert t.data_ptr() != o.data_ptr() and torch.equal(t, o)
            assert not t.requires_grad and o.requires_grad
    for target, online in pairs:  # an online step leaves its target where it was
        with torch.no_grad():
            next(online.parameters()).add_(1.0)
        assert not torch.equal(next(target.parameters()), next(online.parameters()))


# --- optimizers -------------------------------------------------------------------------------------
def _assert_adam(opt: torch.optim.Optimizer, params, lr: float, betas=(0.9, 0.999)) -> None:
    assert type(opt) is torch.optim.Adam
    (group,) = opt.param_groups
    assert _ids(group["params"]) == _ids(params) and len(group["params"]) == len(list(params))
    assert group["lr"] == lr and tuple(group["betas"]) == betas


def test_drqv2_optimizers_are_adam_per_network_at_the_configured_lr():
    a = _drqv2()
    encoder, critic, actor = a.configure_optimizers()
    _assert_adam(encoder, list(a.encoder.parameters()), LR)
    _assert_adam(critic, list(a.critic.parameters()), LR)
    _assert_adam(actor, list(a.actor.parameters()), LR)


def test_sac_optimizers_and_the_temperature_betas():
    a = _sac()
    encoder, critic, actor, alpha = a.configure_optimizers()
    _assert_adam(encoder, list(a.encoder.parameters()), LR)
    _assert_adam(critic, list(a.critic.parameters()), LR)
    _assert_adam(actor, list(a.actor.parameters()), LR)
    _assert_adam(alpha, [a.log_alpha], ALPHA_LR, ALPHA_BETAS)


@pytest.mark.parametrize("aug_optimizer", ["sgd", "adam"])
def test_shiftnorm_optimizers_critic_takes_projector_and_predictor_shift_takes_aug_lr(aug_optimizer):
    a, cfg = _shiftnorm(f"agent.model.aug_optimizer={aug_optimizer}", "agent.model.similarity_predictor=true")
    encoder, critic, aug, actor = a.configure_optimizers()
    _assert_adam(encoder, list(a.encoder.parameters()), LR)
    critic_params = [*a.critic.parameters(), *a.projector.parameters(), *a.predictor.parameters()]
    assert len(list(a.predictor.parameters())) > 0
    _assert_adam(critic, critic_params, LR)
    _assert_adam(actor, list(a.actor.parameters()), LR)
    (group,) = aug.param_groups
    assert _ids(group["params"]) == {id(a.aug.mu), id(a.aug.rho)}
    assert group["lr"] == cfg.aug_lr == 2e-6  # F.1
    assert type(aug) is {"sgd": torch.optim.SGD, "adam": torch.optim.Adam}[aug_optimizer]


def test_shiftnorm_predictor_is_an_mlp_of_the_projection_only_when_asked():
    plain, _ = _shiftnorm()
    assert isinstance(plain.predictor, nn.Identity)
    with_predictor, cfg = _shiftnorm("agent.model.similarity_predictor=true")
    z = torch.randn(5, cfg.similarity_dim)
    assert with_predictor.predictor(z).shape == (5, cfg.similarity_dim)
    hidden = [m for m in with_predictor.predictor.modules() if isinstance(m, nn.Linear)][0]
    assert hidden.out_features == cfg.hidden_dim


# --- the shift's configuration reaches the module ---------------------------------------------------
def test_shiftnorm_shift_starts_at_the_configured_mu_sigma_and_pad():
    a, _ = _shiftnorm("agent.model.shift_pad=3", "agent.model.mu_init=0.5", "agent.model.sigma_init=1.7")
    assert a.aug.pad == 3
    torch.testing.assert_close(a.aug.mu.detach(), torch.full((2,), 0.5))
    torch.testing.assert_close(a.aug.sigma.detach(), torch.full((2,), 1.7))


# --- periods and phases -----------------------------------------------------------------------------
def _sac_batch(env_steps: int):
    b = random_batch(OBS, ACTION_DIM, batch_size=8, seed=env_steps)
    return replace(b, env_steps=env_steps, frames=2 * env_steps)


@pytest.mark.parametrize(("env_steps", "updates"), [(4, True), (5, False)])
def test_sac_soft_updates_its_targets_only_every_critic_target_update_every_steps(env_steps, updates):
    a = _sac(period=2)
    with torch.no_grad():  # targets off their online nets, so a soft update moves them
        for p in [*a.critic_target.parameters(), *a.encoder_target.parameters()]:
            p.add_(0.5)
    # SAC-AE: the Q heads at critic_tau 0.01; its encoder (convs, fc and LayerNorm: encoder and
    # critic.trunk here) at encoder_tau 0.05
    pairs = [
        (a.critic_target.q1, a.critic.q1, 0.01),
        (a.critic_target.q2, a.critic.q2, 0.01),
        (a.critic_target.trunk, a.critic.trunk, 0.05),
        (a.encoder_target, a.encoder, 0.05),
    ]
    covered = sum(len(list(online.parameters())) for _, online, _ in pairs)
    assert covered == len(list(a.critic.parameters())) + len(list(a.encoder.parameters()))
    old = [[p.detach().clone() for p in target.parameters()] for target, _, _ in pairs]
    fit_on(a, [_sac_batch(env_steps)])
    for (target, online, tau), olds in zip(pairs, old, strict=True):
        for t, o, t0 in zip(target.parameters(), online.parameters(), olds, strict=True):
            expected = (1 - tau) * t0 + tau * o.detach() if updates else t0
            torch.testing.assert_close(t.detach(), expected, rtol=1e-6, atol=1e-7)


def test_sac_target_entropy_is_minus_the_action_dim_unless_configured():
    assert _sac().target_entropy == -float(ACTION_DIM)
    assert _sac(target_entropy=-0.5).target_entropy == -0.5


def _spread(agent, env_step: int, n: int = 300) -> float:
    obs = np.random.default_rng(0).integers(0, 256, OBS, dtype=np.uint8)
    torch.manual_seed(1)
    return float(np.stack([agent.act(obs, env_step, eval_mode=False) for _ in range(n)]).std(axis=0).min())


@pytest.mark.parametrize("name", ["drqv2", "sac", "shiftnorm"])
def test_actions_are_uniform_exactly_before_num_expl_steps(name):
    """Uniform on [-1, 1] has std 0.577; after the phase, DrQ-v2's noise (stddev 0.05 here) and SAC's
    squashed Gaussian at init (std ~exp(0) squashed, then tanh'd: well below uniform's for the same
    state, measured 0.2-0.45) are narrower."""
    if name == "drqv2":
        agent = _drqv2(num_expl_steps=10)
    elif name == "sac":
        agent = _sac(num_expl_steps=10)
    else:
        agent, _ = _shiftnorm(
            "agent.model.num_expl_steps=10",
            "task.stddev_schedule.init=0.05",
            "task.stddev_schedule.final=0.05",
        )
    assert _spread(agent, 9) == pytest.approx(1 / np.sqrt(3), abs=0.06)
    assert _spread(agent, 10) < 0.5


# --- ShiftNorm's BatchNorm modes in an update -------------------------------------------------------
def _target_critic_input(agent, batch) -> torch.Tensor:
    """The next-observation features the target critic reads in one update, from a fixed seed."""
    seen: list[torch.Tensor] = []
    agent.critic_target.register_forward_pre_hook(lambda module, args: seen.append(args[0].detach().clone()))
    torch.manual_seed(5)
    fit_on(agent, [batch])
    return seen[0]


@pytest.mark.parametrize("mode", ["train", "eval"])
def test_update_bn_mode_decides_whether_next_features_depend_on_the_rest_of_the_batch(mode):
    """With batch statistics ("train", the default) the encoder normalizes the next observations'
    views over the batch, so sample 0's features move when the other samples change; with running
    statistics ("eval") they do not."""
    overrides = [f"agent.model.update_bn_mode={mode}", "agent.model.use_similarity_eq8=false"]
    b = random_batch(OBS, ACTION_DIM, batch_size=8, seed=3)
    other = replace(b, next_obs=torch.cat([b.next_obs[:1], b.next_obs[1:] // 2]))
    features = []
    for batch in (b, other):
        agent, _ = _shiftnorm(*overrides)
        features.append(_target_critic_input(agent, batch))
    assert features[0].shape[:2] == (2, 8)  # (K views, B)
    moved = (features[0][:, 0] - features[1][:, 0]).abs().max().item()
    if mode == "eval":
        assert moved == 0.0
    else:
        assert moved > 1e-3


def test_update_bn_mode_eval_puts_every_target_and_momentum_net_in_eval_mode():
    agent, _ = _shiftnorm("agent.model.update_bn_mode=eval")
    agent.train()
    agent.set_target_bn_modes()
    for net in (agent.critic_target, agent.momentum_encoder, agent.momentum_trunk):
        assert not any(m.training for m in net.modules())


# --- bad values of ShiftNorm's own options ----------------------------------------------------------
@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("agent.model.aug_optimizer=rmsprop", "aug_optimizer='rmsprop': allowed 'sgd' or 'adam'"),
        ("agent.model.update_bn_mode=frozen", "update_bn_mode='frozen': allowed 'train' or 'eval'"),
        ("agent.model.num_views=0", "num_views must be >= 1, got 0"),
        ("agent.model.batchstats_ref_rate=0", r"batchstats_ref_rate must be in \(0, 1\], got 0"),
        ("agent.model.batchstats_ref_rate=1.5", r"batchstats_ref_rate must be in \(0, 1\], got 1.5"),
        ("agent.model.sigma_init=0", "sigma_init must be > 0 pixels, got 0"),
    ],
)
def test_shiftnorm_rejects_bad_options_by_name(override, message):
    with pytest.raises(Exception, match=message):
        _shiftnorm(override)


def test_shiftnorm_accepts_the_edges_of_its_ranges_and_each_takes_effect():
    one_view, _ = _shiftnorm("agent.model.num_views=1")
    h, _ = one_view.encode_views(torch.randint(0, 256, (4, *OBS)).float())
    assert h.shape[:2] == (1, 4)  # one shifted view of each of the 4 observations
    fit_on(one_view, [random_batch(OBS, ACTION_DIM, batch_size=8, seed=1)])
    assert np.isfinite(one_view._last_logged["train/loss_total_eq10"])

    # rate 1: E(.|X) is the latest batch's unshifted statistics, nothing of the earlier ones
    replacing, _ = _shiftnorm("agent.model.batchstats_ref_rate=1.0")
    reference = replacing.batchstats_reference
    layers, channels = reference.mean.shape
    for mean, var in [(1.0, 2.0), (5.0, 7.0)]:
        reference.update([(torch.full((channels,), mean), torch.full((channels,), var))] * layers)
    assert torch.equal(reference.mean, torch.full((layers, channels), 5.0))
    assert torch.equal(reference.var, torch.full((layers, channels), 7.0))


# --- what one update logs: the values users watch in MLflow ---------------------------------------
def test_shiftnorm_logs_mu_and_sigma_per_axis_and_their_drift_from_the_initial_values():
    """The update moves mu, rho by ~2e-6 (F.1's aug_lr): the logged values are the set ones to 1e-4."""
    agent, _ = _shiftnorm("agent.model.mu_init=0.5", "agent.model.sigma_init=2.0")
    with torch.no_grad():
        agent.aug.mu.copy_(torch.tensor([0.7, -0.2]))
        agent.aug.rho.copy_(torch.log(torch.expm1(torch.tensor([1.5, 3.0]))))  # sigma = (1.5, 3.0)
    fit_on(agent, [random_batch(OBS, ACTION_DIM, batch_size=8, seed=4)])
    logged = agent._last_logged
    expected = {
        "aug/mu_x": 0.7,
        "aug/mu_y": -0.2,
        "aug/sigma_x": 1.5,
        "aug/sigma_y": 3.0,
        "aug/mu_drift": float(np.hypot(0.7 - 0.5, -0.2 - 0.5)),
        "aug/sigma_drift": float(np.hypot(1.5 - 2.0, 3.0 - 2.0)),
    }
    for key, value in expected.items():
        assert logged[key] == pytest.approx(value, abs=1e-4), key


@pytest.mark.parametrize("name", ["drqv2", "sac", "shiftnorm"])
def test_one_update_logs_the_batch_reward_and_the_agents_own_diagnostics(name):
    b = random_batch(OBS, ACTION_DIM, batch_size=8, seed=6)  # env step 5000
    agent = {"drqv2": _drqv2, "sac": _sac}.get(name, lambda: _shiftnorm()[0])()
    fit_on(agent, [b])
    logged = agent._last_logged
    assert logged["train/batch_reward"] == pytest.approx(b.reward.mean().item(), rel=1e-6)
    assert {"train/critic_q", "train/critic_target_q", "train/critic_loss", "train/actor_loss"} <= set(logged)
    if name == "sac":
        assert logged["train/alpha"] == pytest.approx(agent.alpha.item(), rel=1e-3)
    else:
        assert logged["train/stddev"] == pytest.approx(agent.stddev_schedule(b.env_steps))


# --- ShiftNorm's options that change what the update or acting computes -----------------------------
@pytest.mark.parametrize("mean_shift", [True, False])
def test_shiftnorm_acts_on_the_mean_shifted_observation_only_when_asked(mean_shift):
    agent, _ = _shiftnorm(f"agent.model.act_with_mean_shift={str(mean_shift).lower()}")
    with torch.no_grad():
        agent.aug.mu.copy_(torch.tensor([2.0, -1.0]))
    agent.eval()
    obs = random_batch(OBS, ACTION_DIM, batch_size=4, seed=7).obs.float()
    with torch.no_grad():
        seen = agent.encode_for_acting(obs)
        shifted, plain = agent.encoder(agent.aug.mean_shift(obs)), agent.encoder(obs)
    assert not torch.allclose(shifted, plain)
    torch.testing.assert_close(seen, shifted if mean_shift else plain)


def _first_conv_grad(*overrides: str) -> torch.Tensor:
    agent, _ = _shiftnorm(*overrides)
    torch.manual_seed(8)
    fit_on(agent, [random_batch(OBS, ACTION_DIM, batch_size=8, seed=8)])
    return agent.encoder.convs[0].weight.grad.clone()


def test_batchstats_grad_to_encoder_adds_eq9_to_the_encoder_gradient():
    without = _first_conv_grad("agent.model.batchstats_grad_to_encoder=false")
    with_eq9 = _first_conv_grad("agent.model.batchstats_grad_to_encoder=true")
    assert (with_eq9 - without).norm() > 1e-3 * without.norm()


def test_eq9s_unshifted_forward_leaves_the_batchnorm_running_statistics_alone():
    """With and without Eq. 9 the update draws the same shifts and runs the same tracked forwards
    (the shifted views, the next observations' views); Eq. 9 adds an untracked one."""
    buffers = []
    for eq9 in ("true", "false"):
        agent, _ = _shiftnorm(f"agent.model.use_batchstats_eq9={eq9}")
        torch.manual_seed(9)
        fit_on(agent, [random_batch(OBS, ACTION_DIM, batch_size=8, seed=9)])
        buffers.append([(n.running_mean.clone(), n.running_var.clone()) for n in agent.encoder.norms])
    assert buffers[0][0][0].abs().sum() > 0  # the update did move them
    for (m1, v1), (m2, v2) in zip(*buffers, strict=True):
        torch.testing.assert_close(m1, m2)
        torch.testing.assert_close(v1, v2)


def test_ddpg_and_the_shift_refuse_what_they_cannot_do():
    from shiftnorm.agents.ddpg import DDPG
    from shiftnorm.aug.random_shift import shift_by_pixels

    with pytest.raises(ValueError, match="DDPG has no augmentation: shift_pad must be 0, got 4"):
        DDPG(**_drqv2_kwargs())  # shift_pad=4
    with pytest.raises(ValueError, match="square images expected, got 8x6"):
        shift_by_pixels(torch.zeros(1, 3, 8, 6), torch.zeros(1, 2), pad=2)


# --- soft updates of buffers, and gradients for every optimizer's parameters -------------------------
def test_soft_update_averages_float_buffers_and_leaves_the_batch_count_alone():
    """ShiftNorm's momentum nets carry BatchNorm: their running mean *and variance* follow the same
    EMA as the weights (tau of the online value), and the integer ``num_batches_tracked`` is not
    averaged (a lerp of integers is undefined; it stays the target's own count)."""
    from shiftnorm.agents.online import soft_update

    torch.manual_seed(10)
    online, target = nn.BatchNorm2d(3), nn.BatchNorm2d(3)
    with torch.no_grad():
        online.weight.uniform_(0.5, 1.5)
        online.bias.uniform_(-1, 1)
        online.running_mean.copy_(torch.tensor([1.0, -2.0, 0.5]))
        online.running_var.copy_(torch.tensor([4.0, 0.25, 9.0]))
        target.running_mean.copy_(torch.tensor([0.0, 1.0, -1.0]))
        target.running_var.copy_(torch.tensor([1.0, 2.0, 3.0]))
    online.num_batches_tracked.fill_(7)
    target.num_batches_tracked.fill_(3)
    tau = 0.05
    expected = {
        "weight": 0.95 * 1.0 + tau * online.weight.detach(),  # a fresh BatchNorm's weight is 1, bias 0
        "bias": tau * online.bias.detach(),
        "running_mean": torch.tensor([0.95 * 0.0 + 0.05 * 1.0, 0.95 * 1.0 - 0.05 * 2.0, -0.95 + 0.025]),
        "running_var": torch.tensor([0.95 + 0.2, 1.9 + 0.0125, 2.85 + 0.45]),
    }
    soft_update(target, online, tau)
    state = target.state_dict()
    for key, value in expected.items():
        torch.testing.assert_close(state[key], value, rtol=1e-6, atol=1e-7, msg=key)
    assert state["num_batches_tracked"].item() == 3 and state["num_batches_tracked"].dtype == torch.long


def _ddpg():
    from shiftnorm.agents.ddpg import DDPG

    torch.manual_seed(0)
    return DDPG(**{**_drqv2_kwargs(), "shift_pad": 0})


@pytest.mark.parametrize("name", ["drqv2", "sac", "shiftnorm", "ddpg"])
def test_every_optimizer_steps_with_a_gradient_for_each_of_its_parameters(name):
    """The update calls ``zero_grad(set_to_none=True)``, and docs/testing.md counts ``set_to_none=False``
    as an equivalent mutant. That holds only if every parameter an optimizer holds has a gradient when
    it steps: Adam skips a ``None`` gradient but moves a zero one by its momentum."""
    agent = {"drqv2": _drqv2, "sac": _sac, "ddpg": _ddpg}.get(name, lambda: _shiftnorm()[0])()
    steps: list[tuple[int, list[str]]] = []
    names = {id(p): n for n, p in agent.named_parameters()}

    def check(opt, args, kwargs):
        missing = [names.get(id(p), "?") for g in opt.param_groups for p in g["params"] if p.grad is None]
        steps.append((id(opt), missing))

    handle = register_optimizer_step_pre_hook(check)
    try:
        fit_on(agent, [_sac_batch(4), _sac_batch(6)])  # even steps: SAC's actor and targets update
    finally:
        handle.remove()
    stepped = {opt_id for opt_id, _ in steps}
    expected = {id(o.optimizer if hasattr(o, "optimizer") else o) for o in agent.optimizers()}
    assert stepped == expected, "an optimizer never stepped"
    assert all(not missing for _, missing in steps), [m for _, m in steps if m]
