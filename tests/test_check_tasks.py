"""The learning check's own tasks, reacher_dense and point_mass_dense, against the suite's tasks
and the rewards written out here."""

from __future__ import annotations

import numpy as np
import pytest

from shiftnorm.envs import check_tasks
from shiftnorm.envs.dmc import DMCPixels, split_task_name, suite


def test_reacher_dense_starts_every_episode_where_reacher_easy_does():
    dense = check_tasks.load("reacher", "dense", task_kwargs={"random": 7})
    easy = suite.load("reacher", "easy", task_kwargs={"random": 7})
    for _ in range(3):
        dense.reset(), easy.reset()
        np.testing.assert_array_equal(dense.physics.data.qpos, easy.physics.data.qpos)
        np.testing.assert_array_equal(
            dense.physics.named.model.geom_pos["target"], easy.physics.named.model.geom_pos["target"]
        )
        assert dense.physics.named.model.geom_size["target", 0] == 0.05  # reacher_easy's target


def _reward_with_finger_at(env, gap: float) -> float:
    """The reward with the target moved so that the finger's centre sits ``gap`` beyond the sum of
    the two radii (0: touching), along x."""
    physics = env.physics
    radii = physics.named.model.geom_size["target", 0] + physics.named.model.geom_size["finger", 0]
    finger = physics.named.data.geom_xpos["finger"]
    physics.named.model.geom_pos["target", "x"] = finger[0] + radii + gap
    physics.named.model.geom_pos["target", "y"] = finger[1]
    physics.forward()
    return env.task.get_reward(physics)


@pytest.mark.parametrize(
    ("gap", "dense_reward", "easy_reward"),
    [
        (-0.01, 1.0, 1.0),  # on the target: both pay 1
        (-0.001, 1.0, 1.0),  # (exactly touching is one rounding either side of the boundary)
        # off it, a Gaussian that falls to 0.1 at one margin (0.05): 0.1 ** ((gap / 0.05) ** 2)
        (0.025, 0.1**0.25, 0.0),
        (0.05, 0.1, 0.0),
        (0.1, 0.1**4, 0.0),
    ],
)
def test_reacher_dense_pays_off_the_target_where_reacher_easy_pays_nothing(gap, dense_reward, easy_reward):
    dense = check_tasks.load("reacher", "dense", task_kwargs={"random": 3})
    easy = suite.load("reacher", "easy", task_kwargs={"random": 3})
    dense.reset(), easy.reset()
    assert _reward_with_finger_at(dense, gap) == pytest.approx(dense_reward, rel=1e-9, abs=1e-12)
    assert _reward_with_finger_at(easy, gap) == pytest.approx(easy_reward, abs=1e-12)


def test_reacher_dense_is_a_task_name_of_the_pixel_env():
    assert split_task_name("reacher_dense") == ("reacher", "dense")
    env = DMCPixels("reacher_dense", seed=1, image_size=48)
    ts = env.reset()
    assert ts.observation.shape == (9, 48, 48) and env.action_shape == (2,)
    rewards = [env.step(np.zeros(2, dtype=np.float32)).reward for _ in range(3)]
    # the same physics as reacher_dense's own env, two frames an env step (action repeat 2)
    raw = check_tasks.load("reacher", "dense", task_kwargs={"random": 1})
    raw.reset()
    raw_rewards = [raw.step(np.zeros(2)).reward for _ in range(6)]
    np.testing.assert_allclose(rewards, [raw_rewards[i] + raw_rewards[i + 1] for i in (0, 2, 4)], rtol=1e-12)


def test_point_mass_dense_starts_and_moves_as_point_mass_easy():
    dense = check_tasks.load("point_mass", "dense", task_kwargs={"random": 5})
    easy = suite.load("point_mass", "easy", task_kwargs={"random": 5})
    actions = np.random.default_rng(0).uniform(-1, 1, size=(40, 2))
    for _ in range(2):
        dense.reset(), easy.reset()
        np.testing.assert_array_equal(dense.physics.data.qpos, easy.physics.data.qpos)
        for action in actions:
            dense.step(action), easy.step(action)
        # the drawn radius is not physics: contacts are off and the mass is given
        np.testing.assert_array_equal(dense.physics.data.qpos, easy.physics.data.qpos)
        np.testing.assert_array_equal(dense.physics.data.qvel, easy.physics.data.qvel)
    assert dense.physics.named.model.geom_size["pointmass", 0] == 0.03
    assert easy.physics.named.model.geom_size["pointmass", 0] == 0.01
    assert dense.physics.named.model.body_mass["pointmass"] == easy.physics.named.model.body_mass["pointmass"]


@pytest.mark.parametrize(
    ("distance", "control", "dense_reward", "easy_reward"),
    [
        (0.01, (0.0, 0.0), 1.0, 1.0),  # inside the target's radius 0.015: both pay 1
        # off it, a Gaussian that falls to 0.1 at one margin (0.1): 0.1 ** (((d - 0.015) / 0.1) ** 2)
        (0.065, (0.0, 0.0), 0.1**0.25, 0.0),
        (0.115, (0.0, 0.0), 0.1, 0.0),
        (0.215, (0.0, 0.0), 0.1**4, 0.0),
        # the suite's control cost: full actions pay (4 + 0) / 5 of it, half actions (4 + 0.75) / 5
        (0.01, (1.0, -1.0), 0.8, 0.8),
        (0.115, (0.5, 0.5), 0.1 * 4.75 / 5, 0.0),
    ],
)
def test_point_mass_dense_pays_near_the_target_where_point_mass_easy_pays_nothing(
    distance, control, dense_reward, easy_reward
):
    for env, expected in (
        (check_tasks.load("point_mass", "dense", task_kwargs={"random": 2}), dense_reward),
        (suite.load("point_mass", "easy", task_kwargs={"random": 2}), easy_reward),
    ):
        env.reset()
        physics = env.physics
        physics.data.qpos[:] = [distance * 0.6, distance * 0.8]  # the target sits at the origin
        physics.data.ctrl[:] = control
        physics.forward()
        # (the suite's own Gaussian has a margin of one target radius: 8e-12 at 0.065)
        assert env.task.get_reward(physics) == pytest.approx(expected, rel=1e-9, abs=1e-10)


def _pixels_the_mass_covers(task: str) -> int:
    """How many pixels of a 48x48 frame change when the mass moves from one spot to another far off."""
    env = check_tasks.load(*split_task_name(task), task_kwargs={"random": 1})
    env.reset()
    frames = []
    for position in ((-0.15, -0.15), (0.15, 0.15)):
        env.physics.data.qpos[:] = position
        env.physics.forward()
        frames.append(env.physics.render(height=48, width=48, camera_id=0).astype(int))
    return int((np.abs(frames[0] - frames[1]).sum(axis=-1) > 30).sum())


def test_point_mass_dense_is_a_task_name_of_the_pixel_env_and_its_mass_is_seen():
    assert split_task_name("point_mass_dense") == ("point_mass", "dense")
    env = DMCPixels("point_mass_dense", seed=1, image_size=48)
    ts = env.reset()
    assert ts.observation.shape == (9, 48, 48) and env.action_shape == (2,)
    # the mass drawn at 3x the suite's radius covers more pixels (at both spots, edges antialiased)
    dense, easy = _pixels_the_mass_covers("point_mass_dense"), _pixels_the_mass_covers("point_mass_easy")
    assert 2 <= easy <= 12 and 4 * easy <= dense <= 80, (dense, easy)  # measured: 46 and 8
