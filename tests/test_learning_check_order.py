"""The learning check's order test (shiftnorm.learn_check_order): a run's closed-loop return against
its own actions replayed in a random order, on real cartpole_swingup episodes, and how the judge
uses it."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

from shiftnorm.config.compose import CONF_DIR
from shiftnorm.envs.dmc import DMCPixels, RenderEffects
from shiftnorm.learn_check import load_check_config
from shiftnorm.learn_check_baselines import constant_action_return
from shiftnorm.learn_check_judge import RunResult, judge
from shiftnorm.learn_check_order import order_test, recorded_episodes, replay
from shiftnorm.train import EVAL_SEED_OFFSET

CHECK = load_check_config(CONF_DIR / "learn_check.yaml")
SEED = 2


def _envs() -> tuple[list[DMCPixels], Callable[[], DMCPixels]]:
    """A factory of the eval env of SEED (small, cheap pixels: the test reads the physics) and the
    envs it made, in order."""
    made: list[DMCPixels] = []

    def make() -> DMCPixels:
        render = RenderEffects(shadows=False, reflections=False, multisampling=False)
        env = DMCPixels(
            "cartpole_swingup", seed=SEED + EVAL_SEED_OFFSET, action_repeat=2, frame_stack=3, image_size=16,
            camera_id=0, render=render,
        )  # fmt: skip
        made.append(env)
        return env

    return made, make


def test_a_constant_action_gains_nothing_and_scores_the_physics_only_baseline() -> None:
    """Holding 0.4 (near the best constant action) closed loop is the state-blind baseline's return,
    computed on a physics-only env of the same episodes; shuffling identical actions changes nothing."""
    _, make = _envs()
    test = order_test(make, lambda obs, step, eval_mode: np.array([0.4], dtype=np.float32), 2, 0)
    held = np.array([0.4], dtype=np.float32).astype(np.float64)  # the policy's float32 0.4, exactly
    baseline = constant_action_return("cartpole_swingup", SEED, 2, held)
    assert test.closed_loop == pytest.approx(baseline, abs=1e-9)
    assert 150.0 < test.closed_loop < 200.0  # ~175 on cartpole_swingup (docs/learning-check.md)
    assert test.gain == 0.0


def _pump(state_of: Callable[[], DMCPixels]) -> Callable[[np.ndarray, int, bool], np.ndarray]:
    """An energy pump (push against the pole's swing: -sign(angular velocity x cos angle)) that reads
    the state of the env ``state_of()`` returns, each step."""

    def policy(obs: np.ndarray, step: int, eval_mode: bool) -> np.ndarray:
        data = state_of()._env.physics.data
        angle, velocity = data.qpos[1], data.qvel[1]
        return np.array([-np.sign(velocity * np.cos(angle)) or 1.0], dtype=np.float32)

    return policy


def test_a_policy_that_acts_on_the_state_gains_over_its_shuffled_actions() -> None:
    """The pump's own actions in a random order lose most of its return (measured: 145.3 closed loop,
    76.2 shuffled); replayed in their order they give it back exactly (the physics is deterministic)."""
    made, make = _envs()
    test = order_test(make, _pump(lambda: made[0]), 2, 0)  # the closed loop runs on the first env made
    assert test.closed_loop > 120.0
    assert test.gain > 50.0
    env = make()
    closed, sequences = recorded_episodes(env, _pump(lambda: env), 2, 0)
    assert np.mean(closed) == pytest.approx(test.closed_loop, abs=1e-9)  # a fresh env: the same episodes
    assert [len(s) for s in sequences] == [500, 500]  # 1000 frames, action repeat 2
    assert replay(make(), sequences) == pytest.approx(closed, abs=1e-9)


def _run(
    agent: str, score: float, closed: float | None = None, shuffled: float | None = None, control_of=None
):
    curve = [(0, 10.0), (10000, score), (20000, score)]
    return RunResult(agent, 1, "abc", "FINISHED", 0, 1.0, curve, control_of, "32-true", "2", closed, shuffled)


def test_the_judge_fails_a_run_that_reaches_its_threshold_without_the_order_test() -> None:
    check = {**CHECK, "min_passing_seeds": None, "min_gain_over_shuffled_order": 30}
    random = RunResult("random", 1, "r", "FINISHED", 0, 1.0, [(0, 50.0), (10000, 50.0)])
    constant = {1: 75.0}
    assert judge(check, [random, _run("drqv2", 170.0, 170.0, 100.0)], constant) == []
    assert judge(check, [random, _run("drqv2", 170.0, 170.0, 150.0)], constant) == [
        "drqv2 seed 1: its own actions in a random order score 150.0, 20.0 below its closed loop's 170.0 "
        "(at least 30 needed): not shown to act on its pixels"
    ]
    assert judge(check, [random, _run("drqv2", 170.0)], constant) == [
        "drqv2 seed 1: no order test (no final.ckpt of run abc found)"
    ]
    # below its threshold a run fails on its score alone, order test or not
    assert judge(check, [random, _run("drqv2", 140.0)], constant) == [
        "drqv2 seed 1: mean of the last 2 eval returns 140.0 < threshold 150"
    ]
    # null: no order test, the returns alone judge
    no_test = {**check, "min_gain_over_shuffled_order": None}
    assert judge(no_test, [random, _run("drqv2", 170.0)], constant) == []


def test_a_control_that_reaches_its_threshold_without_acting_on_its_pixels_is_caught() -> None:
    check = {**CHECK, "min_gain_over_shuffled_order": 30}
    flat = _run("blind", 170.0, 170.0, 170.0, control_of="shiftnorm")
    assert judge(check, [flat], {}) == []
    learned = _run("blind", 170.0, 170.0, 60.0, control_of="shiftnorm")
    assert judge(check, [learned], {}) == [
        "control blind seed 1: mean of the last 2 eval returns 170.0 >= shiftnorm's threshold 150; "
        "the check cannot tell this broken build from a healthy one"
    ]


@pytest.mark.parametrize("value", [-1, "30", True])
def test_a_bad_minimum_gain_is_refused_in_one_line(tmp_path: Path, value) -> None:
    OmegaConf.save(OmegaConf.create({**CHECK, "min_gain_over_shuffled_order": value}), tmp_path / "c.yaml")
    with pytest.raises(ValueError, match=r"min_gain_over_shuffled_order=.* \(allowed: null for no order"):
        load_check_config(tmp_path / "c.yaml")
