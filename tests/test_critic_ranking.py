"""scripts/critic_ranking.py's statistics and branches, against independent computations: the
binomial tail and Spearman's rho against scipy's, and a branch's discounted return against the same
actions replayed from the episode's start on a fresh env (docs/learning-check.md, "Does the critic
rank actions as the env does?")."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
import torch
from scipy import stats

from shiftnorm.envs.dmc import DMCPixels, RenderEffects

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "critic_ranking.py"


def _script():
    spec = importlib.util.spec_from_file_location("critic_ranking", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize(("k", "n"), [(0, 5), (3, 5), (5, 5), (31, 50), (25, 50), (60, 100)])
def test_the_one_sided_binomial_p_is_the_upper_tail_of_binomial_n_one_half(k: int, n: int) -> None:
    # P(X >= k) = P(X > k - 1): scipy's survival function at k - 1
    assert _script().one_sided_binomial_p(k, n) == pytest.approx(stats.binom.sf(k - 1, n, 0.5), rel=1e-12)


def test_the_rank_correlation_is_spearmans_rho() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=40)
    y = 0.5 * x + rng.normal(size=40)
    rank_correlation = _script().rank_correlation
    assert rank_correlation(x, y) == pytest.approx(stats.spearmanr(x, y).statistic, abs=1e-12)
    assert rank_correlation(x, np.exp(x)) == pytest.approx(1.0)  # any increasing map ranks the same
    assert rank_correlation(x, -(x**3)) == pytest.approx(-1.0)


class _Policy:
    """A deterministic policy of the pixels (the script calls ``act(obs, step, eval_mode)``)."""

    def act(self, obs: np.ndarray, step: int, eval_mode: bool) -> np.ndarray:
        return np.array([np.tanh(obs[-3:].mean() / 64.0 - 1.0)], np.float32)


def _env() -> DMCPixels:
    cheap = RenderEffects(shadows=False, reflections=False, multisampling=False)
    return DMCPixels("cartpole_swingup", seed=3, action_repeat=8, image_size=24, render=cheap)


def test_a_branch_return_is_the_discounted_return_of_its_action_then_the_policy() -> None:
    """R(a) from a kept state, as the script computes it, against the same episode played from its
    reset on a fresh env: the prefix's actions, then ``a``, then the policy, discounted by hand."""
    script, policy, gamma, horizon = _script(), _Policy(), 0.9, 6
    prefix = [np.array([a], np.float32) for a in (0.7, -0.2, 1.0, -1.0, 0.3)]
    env = _env()
    env.reset()
    for action in prefix:
        env.step(action)
    snap = env.snapshot()
    for action in (np.ones(1, np.float32), -np.ones(1, np.float32)):
        branched = script.branch_return(env, policy, snap, action, horizon, 0, gamma)
        fresh = _env()
        ts = fresh.reset()
        for a in prefix:
            ts = fresh.step(a)
        rewards = []
        ts = fresh.step(action)
        rewards.append(ts.reward)
        for _ in range(horizon):
            ts = fresh.step(policy.act(ts.observation, 0, True))
            rewards.append(ts.reward)
        expected = sum(r * gamma**t for t, r in enumerate(rewards))
        assert branched == pytest.approx(expected, rel=1e-12, abs=1e-12)
    # the two branches differ: a one-step counterfactual changes what follows
    assert script.branch_return(
        env, policy, snap, np.ones(1, np.float32), horizon, 0, gamma
    ) != pytest.approx(script.branch_return(env, policy, snap, -np.ones(1, np.float32), horizon, 0, gamma))


class _KnownCritic(torch.nn.Module):
    """An agent whose critic heads are known functions of the action and the encoded frames:
    Q1(h, a) = 3a + sum(h), Q2(h, a) = a^2 - 2a + sum(h) + 1. It records the mode it was called in."""

    def __init__(self) -> None:
        super().__init__()
        self.modes: list[bool] = []

    def _obs_tensor(self, obs: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(obs).unsqueeze(0).float()

    def encode_for_acting(self, obs: torch.Tensor) -> torch.Tensor:
        self.modes.append(self.training)
        return obs.flatten(1)[:, :2] / 100.0

    def critic(self, h: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        s = h.sum(dim=1, keepdim=True)
        return 3 * action + s, action**2 - 2 * action + s + 1


def test_the_action_gap_is_the_min_of_the_two_heads_at_plus_one_minus_at_minus_one() -> None:
    # by hand: at a = +1, Q1 = 3 + s and Q2 = s: min = s; at a = -1, Q1 = -3 + s and Q2 = 4 + s:
    # min = s - 3; the gap is s - (s - 3) = 3, whatever the frames (s cancels). One head alone would
    # give 6 (Q1) or -4 (Q2), the max of the two 7, the sign flipped -3.
    agent = _KnownCritic()
    agent.train(True)
    obs = np.arange(12, dtype=np.uint8).reshape(3, 2, 2)
    assert _script().action_gap(agent, obs) == pytest.approx(3.0, abs=1e-6)
    assert agent.modes == [False]  # the frames are encoded in eval mode (BatchNorm's running stats)
    assert agent.training  # and the mode is restored after
