"""Random feedback policies (shiftnorm.learn_check_feedback), against rollouts written here."""

from __future__ import annotations

import numpy as np
import pytest
from dm_control import suite

from shiftnorm.config.compose import CONF_DIR
from shiftnorm.learn_check_baselines import constant_action_return, eval_env
from shiftnorm.learn_check_feedback import (
    FeedbackPolicy,
    closed_and_shuffled,
    main,
    random_feedback_returns,
    summary,
)
from shiftnorm.train import EVAL_SEED_OFFSET

TASK, SEED, REPEAT = "cartpole_swingup", 3, 2


def pump(observation: np.ndarray) -> np.ndarray:
    """Energy pumping on cartpole (position = x, cos, sin; velocity = x', theta'): the textbook
    swing-up law, bang-bang on the sign of theta' cos(theta) (the opposite sign in this model's
    convention: the other one scores 0.1 here); timing is all it has."""
    cos, theta_dot = observation[1], observation[4]
    return np.array([-1.0 if theta_dot * cos >= 0 else 1.0])


def own_rollout(policy, episodes: int) -> float:
    """The closed-loop mean return with dm_control directly: each action held for REPEAT steps."""
    env = suite.load("cartpole", "swingup", task_kwargs={"random": SEED + EVAL_SEED_OFFSET})
    total = 0.0
    for _ in range(episodes):
        ts = env.reset()
        while not ts.last():
            o = np.concatenate([ts.observation["position"], ts.observation["velocity"]])
            a = policy(o)
            for _ in range(REPEAT):
                ts = env.step(a)
                total += ts.reward
    return total / episodes


def test_a_policy_with_no_weights_is_the_constant_push_and_gains_nothing_from_its_order() -> None:
    push = FeedbackPolicy(np.zeros((1, 5)), np.array([0.5]), np.ones(5))
    closed, shuffled = closed_and_shuffled(eval_env(TASK, SEED), SEED, 2, REPEAT, push)
    assert closed == pytest.approx(constant_action_return(TASK, SEED, 2, np.array([1.0])), abs=1e-9)
    assert shuffled == pytest.approx(closed, abs=1e-9)
    assert 60 < closed < 90  # the saturated push, ~75 (docs/learning-check.md)


def test_the_closed_loop_is_a_plain_rollout_and_timing_is_what_pumping_earns() -> None:
    closed, shuffled = closed_and_shuffled(eval_env(TASK, SEED), SEED, 2, REPEAT, pump)
    assert closed == pytest.approx(own_rollout(pump, 2), abs=1e-9)
    assert closed - shuffled > 30  # the same actions at times the state did not choose earn less


def test_random_policies_are_bang_bang_drawn_alike_on_every_seed_and_scored_closed_and_shuffled() -> None:
    first = random_feedback_returns(TASK, SEED, 1, REPEAT, policies=3)
    again = random_feedback_returns(TASK, SEED, 1, REPEAT, policies=3)
    assert first.shape == (3, 2)
    np.testing.assert_array_equal(first, again)
    assert np.all((first >= 0) & (first <= 1000))
    assert not np.allclose(first[:, 0], first[0, 0])  # three draws, three different laws


def test_the_summary_counts_the_fraction_reaching_each_threshold_with_and_without_the_order_gain() -> None:
    returns = np.array([[200.0, 100.0], [160.0, 150.0], [100.0, 0.0], [150.0, 119.0]])
    lines = summary(returns, [150.0, 190.0], min_gain=30.0)
    assert lines[1] == ">= 150: 75.0% of 4; and gain >= 30: 50.0%"
    assert lines[2] == ">= 190: 25.0% of 4; and gain >= 30: 25.0%"
    assert lines[0].endswith("max 200.0")


def test_no_policies_is_refused_in_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["--policies", "0", "--seeds", "1"])
    assert exit_info.value.code == 2
    assert capsys.readouterr().err.strip() == "error: --policies=0 (allowed: an integer >= 1)"


def test_another_check_config_scores_its_task_at_its_action_repeat(tmp_path, capsys) -> None:
    """``--config``: the task and the action repeat of that config's preset and task (point_mass_dense,
    8), not the shipped check's (cartpole_swingup, 2)."""
    config = tmp_path / "check.yaml"
    shipped = (CONF_DIR / "learn_check.yaml").read_text()
    config.write_text(shipped.replace("task: cartpole_swingup", "task: point_mass_dense", 1))
    main(["--config", str(config), "--seeds", "1", "--policies", "1", "--thresholds", "1"])
    ((closed, _),) = random_feedback_returns("point_mass_dense", 1, 10, 8, 1)
    first = capsys.readouterr().out.splitlines()[0]
    assert first.startswith("point_mass_dense seed 1: closed loop:") and first.endswith(f"max {closed:.1f}")


def test_a_missing_config_is_refused_in_one_line(tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["--config", str(tmp_path / "nope.yaml"), "--seeds", "1"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: --config={tmp_path / 'nope.yaml'}: ") and "\n" not in err
