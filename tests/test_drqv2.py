import numpy as np
import torch

from shiftnorm.agents.drqv2 import DrQV2
from shiftnorm.agents.online import soft_update
from shiftnorm.nets.encoder import ConvEncoder, conv_output_size
from shiftnorm.nets.exploration import noisy_action

OBS = (9, 84, 84)


def _agent(**kw):
    args = dict(
        obs_shape=OBS,
        action_shape=(2,),
        lr=1e-4,
        feature_dim=16,
        hidden_dim=32,
        critic_target_tau=0.01,
        stddev_schedule={"init": 1.0, "final": 0.1, "duration_steps": 100},
        stddev_clip=0.3,
        num_expl_steps=10,
        shift_pad=4,
    )
    args.update(kw)
    return DrQV2(**args)


def _batch(n=4, seed=0):
    g = torch.Generator().manual_seed(seed)
    obs = torch.randint(0, 256, (n, *OBS), generator=g).float()
    next_obs = torch.randint(0, 256, (n, *OBS), generator=g).float()
    action = torch.rand(n, 2, generator=g) * 2 - 1
    return obs, action, torch.rand(n, 1, generator=g), torch.full((n, 1), 0.99**3), next_obs


def test_encoder_shape_matches_drqv2():
    enc = ConvEncoder(OBS)
    assert conv_output_size(84) == 35 and enc.repr_dim == 32 * 35 * 35
    assert enc(torch.zeros(2, *OBS)).shape == (2, 32 * 35 * 35)


def test_soft_update_formula():
    online, target = torch.nn.Linear(3, 2), torch.nn.Linear(3, 2)
    before = [p.clone() for p in target.parameters()]
    soft_update(target, online, 0.01)
    for b, t, o in zip(before, target.parameters(), online.parameters(), strict=True):
        torch.testing.assert_close(t, 0.99 * b + 0.01 * o)


def test_critic_loss_trains_encoder_and_critic_not_actor():
    agent = _agent()
    obs, action, reward, discount, next_obs = _batch()
    h = agent.encoder(obs)
    with torch.no_grad():
        next_h = agent.encoder(next_obs)
    loss, info = agent.critic_loss(agent.critic.trunk(h), action, reward, discount, next_h, stddev=0.5)
    loss.backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in agent.encoder.parameters())
    assert agent.critic.q1[0].weight.grad.abs().sum() > 0
    assert all(p.grad is None for p in agent.actor.parameters())
    assert all(p.grad is None for p in agent.critic_target.parameters())
    assert set(info) == {"train/critic_q", "train/critic_target_q"}


def test_critic_loss_value_matches_clipped_double_q_target():
    agent = _agent()
    obs, action, reward, discount, next_obs = _batch()
    h, next_h = agent.encoder(obs), agent.encoder(next_obs)
    torch.manual_seed(3)
    loss, _ = agent.critic_loss(agent.critic.trunk(h), action, reward, discount, next_h, stddev=0.5)
    torch.manual_seed(3)
    next_action = noisy_action(agent.actor(next_h), 0.5, 0.3)
    t1, t2 = agent.critic_target(next_h, next_action)
    target = reward + discount * torch.min(t1, t2)
    q1, q2 = agent.critic(h, action)
    expected = ((q1 - target) ** 2).mean() + ((q2 - target) ** 2).mean()
    torch.testing.assert_close(loss, expected)


def test_actor_loss_on_detached_features_leaves_encoder_alone():
    agent = _agent()
    obs = _batch()[0]
    h = agent.encoder(obs)
    agent.actor_loss(h.detach(), stddev=0.2).backward()
    assert all(p.grad is None for p in agent.encoder.parameters())
    assert agent.actor.policy[0].weight.grad.abs().sum() > 0


def test_act_exploration_phases():
    torch.manual_seed(0)
    agent = _agent()
    obs = np.random.default_rng(0).integers(0, 256, OBS, dtype=np.uint8)
    a_eval = agent.act(obs, env_step=0, eval_mode=True)
    assert a_eval.shape == (2,) and a_eval.dtype == np.float32
    np.testing.assert_array_equal(a_eval, agent.act(obs, env_step=10**6, eval_mode=True))
    n = 2000
    random_actions = np.stack([agent.act(obs, 0, False) for _ in range(n)])
    # uniform on [-1, 1]: mean 0 (standard error 0.013 at n = 2000), variance 1/3 (s.e. 0.0067)
    assert random_actions.min() >= -1.0 and random_actions.max() <= 1.0
    np.testing.assert_allclose(random_actions.mean(axis=0), 0.0, atol=0.05)
    np.testing.assert_allclose(random_actions.var(axis=0), 1 / 3, atol=0.027)
    noisy = np.stack([agent.act(obs, 1000, False) for _ in range(n)])
    assert np.abs(noisy).max() < 1.0
    # the schedule's final stddev 0.1 around the deterministic action: the sample std's standard
    # error is 0.1 / sqrt(2n) = 0.0016 and the mean's 0.0022, so 4 of each bound them
    np.testing.assert_allclose(noisy.std(axis=0), 0.1, atol=0.0064)
    np.testing.assert_allclose(noisy.mean(axis=0), a_eval, atol=0.009)
