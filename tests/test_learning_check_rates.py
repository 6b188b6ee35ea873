"""The learning check's k-of-n arithmetic and its state-blind baselines, against computations here."""

from __future__ import annotations

import numpy as np
import pytest
from dm_control import suite

from shiftnorm.learn_check_baselines import best_constant_action_return, constant_action_return
from shiftnorm.learn_check_rates import healthy_failure_rate, largest_k_within, passing_seeds_distribution
from shiftnorm.train import EVAL_SEED_OFFSET


def _beta_binomial_by_quadrature(n: int, passed: int, runs: int) -> np.ndarray:
    """P(i of n pass), integrating the binomial over p's Beta(passed+1, failed+1) posterior numerically."""
    p = (np.arange(200000) + 0.5) / 200000
    posterior = p**passed * (1 - p) ** (runs - passed)
    posterior /= posterior.sum()
    from math import comb

    return np.array([(comb(n, i) * p**i * (1 - p) ** (n - i) * posterior).sum() for i in range(n + 1)])


@pytest.mark.parametrize(("n", "passed", "runs"), [(5, 3, 3), (5, 3, 5), (2, 3, 5), (7, 0, 4)])
def test_passing_seeds_follow_the_binomial_averaged_over_the_posterior(n, passed, runs) -> None:
    got = passing_seeds_distribution(n, passed, runs)
    np.testing.assert_allclose(got, _beta_binomial_by_quadrature(n, passed, runs), rtol=1e-6, atol=1e-9)
    assert sum(got) == pytest.approx(1.0)


def test_with_no_record_every_count_of_passing_seeds_is_equally_likely() -> None:
    # the uniform prior alone: the beta-binomial(n, 1, 1) is uniform on 0..n
    assert passing_seeds_distribution(4, 0, 0) == pytest.approx([0.2] * 5)


def test_healthy_failure_rates_of_the_recorded_outcomes() -> None:
    # worked by hand: 3 of 3 recorded passes -> p ~ Beta(4, 1); every one of 2 seeds must pass:
    # 1 - E[p^2] = 1 - (4 * 5) / (5 * 6) = 1/3
    assert healthy_failure_rate(2, 2, passed=3, runs=3) == pytest.approx(1 / 3)
    # 3 of 5 -> Beta(4, 3): no seed of 5 passes with E[(1-p)^5] = B(4, 8) / B(4, 3) = 1/22
    assert healthy_failure_rate(5, 1, passed=3, runs=5) == pytest.approx(1 / 22)
    assert healthy_failure_rate(5, 0, passed=3, runs=5) == 0.0
    # the strictest k within 5%: k = 2 of 5 fails 3 of 3's p ~ Beta(4, 1) 4.0% of the time, k = 3 12%
    assert healthy_failure_rate(5, 2, 3, 3) == pytest.approx(0.0397, abs=1e-4)
    assert largest_k_within(5, 3, 3, 0.05) == 2
    assert largest_k_within(5, 3, 5, 0.05) == 1
    assert largest_k_within(5, 3, 5, 0.01) is None
    with pytest.raises(ValueError, match="passed=4 of runs=3"):
        passing_seeds_distribution(5, 4, 3)


def _held_return(task: str, seed: int, episodes: int, action: np.ndarray) -> float:
    domain, name = task.split("_", 1)
    env = suite.load(domain, name, task_kwargs={"random": seed + EVAL_SEED_OFFSET})
    spec = env.action_spec()
    scaled = spec.minimum + (action + 1.0) / 2.0 * (spec.maximum - spec.minimum)
    total = 0.0
    for _ in range(episodes):
        ts = env.reset()
        while not ts.last():
            ts = env.step(scaled)
            total += ts.reward
    return total / episodes


def test_a_constant_action_is_scored_on_the_evaluation_env_s_own_episodes() -> None:
    action = np.array([0.3, -0.6])
    assert constant_action_return("reacher_easy", 2, 2, action) == pytest.approx(
        _held_return("reacher_easy", 2, 2, action)
    )


def test_the_search_over_several_components_beats_the_best_action_on_the_diagonal() -> None:
    # reacher_easy's two joints: on a 3-level grid the diagonal a * (1, 1) is all the old search tried
    diagonal = max(_held_return("reacher_easy", 1, 1, np.full(2, a)) for a in (-1.0, 0.0, 1.0))
    searched = best_constant_action_return("reacher_easy", 1, 1, levels=3, sweeps=1, sweep_levels=5)
    off_diagonal = [
        _held_return("reacher_easy", 1, 1, np.array([a, b]))
        for a in np.linspace(-1, 1, 5)
        for b in np.linspace(-1, 1, 5)
    ]
    assert diagonal < searched <= max(off_diagonal) + 1e-9
    assert best_constant_action_return("reacher_easy", 1, 1, levels=3, sweeps=0) == pytest.approx(diagonal)


def test_the_check_states_its_seed_rule_per_precision_and_keeps_calibrated_records_within_bound() -> None:
    from shiftnorm.config.compose import CONF_DIR
    from shiftnorm.learn_check import load_check_config
    from shiftnorm.learn_check_rates import seed_rule_lines

    check = {
        "seeds": [1, 2, 3, 4, 5],
        "min_passing_seeds": 2,
        "max_healthy_failure_rate": 0.05,
        "recorded_runs": {
            "drqv2": {"bf16-mixed": {"passed": 3, "runs": 3}},
            "shiftnorm": {"bf16-mixed": {"passed": 3, "runs": 5}, "32-true": {"passed": 0, "runs": 1}},
        },
    }
    assert seed_rule_lines(check, {"drqv2": {"bf16-mixed", "32-true"}, "shiftnorm": {"bf16-mixed"}}) == [
        "drqv2 in 32-true: at least 2 of 5 seeds must pass; no healthy run is recorded in 32-true: how "
        "often that fails a healthy build is unknown",
        "drqv2 in bf16-mixed: at least 2 of 5 seeds must pass; a healthy build fails that an estimated 4.0% "
        "of the time (3 of 3 recorded healthy runs in bf16-mixed passed; the strictest k within 5%: 2)",
        "shiftnorm in bf16-mixed: at least 2 of 5 seeds must pass; a healthy build fails that an estimated "
        "17.5% of the time (3 of 5 recorded healthy runs in bf16-mixed passed; the strictest k within 5%: "
        "1); NOT within 5%: in bf16-mixed a fail says little about the build",
    ]
    # no runs judged yet (or none that logged a precision): every recorded precision is stated
    assert [line.split(":")[0] for line in seed_rule_lines(check)] == [
        "drqv2 in bf16-mixed",
        "shiftnorm in 32-true",
        "shiftnorm in bf16-mixed",
    ]
    # the shipped config: every record it keeps (since 2026-12-24 fp32 only, both learners) is within
    # its bound, so a new recorded failure that pushes a rule past it fails here
    real = load_check_config(CONF_DIR / "learn_check.yaml")
    n, k = len(real["seeds"]), real["min_passing_seeds"] or len(real["seeds"])
    records = [(a, p, r) for a, by_p in real["recorded_runs"].items() for p, r in by_p.items()]
    assert {(a, p) for a, p, _ in records} == {("drqv2", "32-true"), ("shiftnorm", "32-true")}
    for agent, precision, record in records:
        rate = healthy_failure_rate(n, k, record["passed"], record["runs"])
        assert rate <= real["max_healthy_failure_rate"], (agent, precision, rate)
