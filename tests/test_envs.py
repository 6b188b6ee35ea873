"""DMCPixels against real dm_control (no mocks): frame stacking, action repeat, seeding, task configs.

Rendering is the cost here (~20 ms per 84x84 frame), so most tests take only a few steps; the one
full-episode test renders 500 frames.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

# dm_control's suite as the module imported it, after it set MUJOCO_GL=egl for headless rendering
from shiftnorm.envs import check_tasks
from shiftnorm.envs.dmc import PAPER_TASKS, DMCPixels, RenderEffects, split_task_name, suite

TASK_DIR = Path(__file__).resolve().parents[1] / "conf" / "task"
TASK_FILES = sorted(TASK_DIR.glob("*.yaml"))


def _check_timestep_arrays(ts, env: DMCPixels, frame_stack: int = 3, size: int = 84) -> None:
    assert ts.observation.dtype == np.uint8
    assert ts.observation.shape == (3 * frame_stack, size, size)
    assert ts.frame.dtype == np.uint8
    assert ts.frame.shape == (3, size, size)
    np.testing.assert_array_equal(ts.frame, ts.observation[-3:])
    assert ts.action.dtype == np.float32
    assert ts.action.shape == env.action_shape
    assert isinstance(ts.reward, float)
    assert isinstance(ts.discount, float)


def _render(env: DMCPixels) -> np.ndarray:
    """What the current physics state looks like from the env's camera, CHW."""
    pixels = env.physics.render(height=env.image_size, width=env.image_size, camera_id=env.camera_id)
    return pixels.transpose(2, 0, 1)


def test_reset_repeats_first_frame_and_zero_action():
    env = DMCPixels("cartpole_swingup", seed=0)
    assert env.observation_shape == (9, 84, 84)
    assert env.action_shape == (1,)
    ts = env.reset()
    _check_timestep_arrays(ts, env)
    np.testing.assert_array_equal(ts.observation[0:3], ts.observation[3:6])
    np.testing.assert_array_equal(ts.observation[3:6], ts.observation[6:9])
    np.testing.assert_array_equal(ts.frame, _render(env))
    assert ts.frame.std() > 0  # a real rendered image, not a blank buffer
    np.testing.assert_array_equal(ts.action, np.zeros(1, dtype=np.float32))
    assert ts.reward == 0.0
    assert ts.discount == 1.0
    assert ts.first is True
    assert ts.last is False


@pytest.mark.parametrize(("frame_stack", "image_size"), [(3, 84), (2, 48)])
def test_observation_stacks_last_frames_oldest_first(frame_stack, image_size):
    env = DMCPixels("walker_walk", seed=3, frame_stack=frame_stack, image_size=image_size)
    assert env.observation_shape == (3 * frame_stack, image_size, image_size)
    rng = np.random.default_rng(0)
    ts = env.reset()
    frames = [ts.frame.copy()]
    for t in range(1, 5):
        action = rng.uniform(-1, 1, env.action_shape).astype(np.float32)
        ts = env.step(action)
        _check_timestep_arrays(ts, env, frame_stack, image_size)
        np.testing.assert_array_equal(ts.frame, _render(env))
        np.testing.assert_array_equal(ts.action, action)
        assert ts.first is False and ts.last is False
        frames.append(ts.frame.copy())
        # frames t-k+1 .. t, oldest first, the first frame repeated while t < k-1
        expected = np.concatenate([frames[max(t - i, 0)] for i in range(frame_stack - 1, -1, -1)], axis=0)
        np.testing.assert_array_equal(ts.observation, expected)
    # consecutive frames of a moving walker differ, so the stack check above is not vacuous
    assert not np.array_equal(frames[-1], frames[-2])


@pytest.mark.parametrize("action_repeat", [2, 4])
def test_action_repeat_sums_rewards_of_raw_dm_control(action_repeat):
    seed = 7
    env = DMCPixels("walker_walk", seed=seed, action_repeat=action_repeat, image_size=32)
    raw = suite.load("walker", "walk", task_kwargs={"random": seed})
    assert env.action_shape == raw.action_spec().shape
    env.reset()
    raw.reset()
    np.testing.assert_array_equal(env.physics.get_state(), raw.physics.get_state())
    rng = np.random.default_rng(1)
    differs_from_last_substep = False
    for _ in range(8):
        action = rng.uniform(-1, 1, env.action_shape).astype(np.float32)
        ts = env.step(action)
        sub_rewards, sub_discounts = [], []
        for _ in range(action_repeat):
            raw_ts = raw.step(action)
            sub_rewards.append(raw_ts.reward)
            sub_discounts.append(raw_ts.discount)
        assert ts.reward == pytest.approx(sum(sub_rewards), rel=1e-12, abs=1e-12)
        assert ts.discount == pytest.approx(float(np.prod(sub_discounts)))
        assert ts.discount == 1.0  # walker never terminates
        # the wrapper advanced the simulator exactly action_repeat physics steps
        np.testing.assert_array_equal(env.physics.get_state(), raw.physics.get_state())
        differs_from_last_substep |= abs(ts.reward - sub_rewards[-1]) > 1e-3
    assert differs_from_last_substep  # rewards really are summed, not just the last one kept
    assert env.physics.data.time == pytest.approx(8 * action_repeat * raw.control_timestep())


def test_cartpole_episode_is_500_steps_of_1000_frames():
    # cheap pixels: the episode's length does not depend on the effects (a step costs 5 ms, not 33)
    cheap = RenderEffects(shadows=False, reflections=False, multisampling=False)
    env = DMCPixels("cartpole_swingup", seed=0, action_repeat=2, render=cheap)
    ts = env.reset()
    zero = np.zeros(env.action_shape, dtype=np.float32)
    lasts = []
    steps = 0
    while not ts.last:
        ts = env.step(zero)
        steps += 1
        lasts.append(ts.last)
        assert steps <= 500, "episode did not end after 1000 frames"
    assert steps == 500
    assert lasts == [False] * 499 + [True]
    assert ts.discount == 1.0  # time limit, not termination
    assert env.physics.data.time == pytest.approx(10.0)  # 1000 frames x 0.01 s
    _check_timestep_arrays(ts, env)
    # a fresh episode starts after reset
    ts = env.reset()
    assert ts.first and not ts.last


def test_same_seed_same_first_observation_different_seed_differs():
    for task in ("cartpole_swingup", "reacher_easy"):
        a = DMCPixels(task, seed=11).reset().observation
        b = DMCPixels(task, seed=11).reset().observation
        c = DMCPixels(task, seed=12).reset().observation
        np.testing.assert_array_equal(a, b)
        assert not np.array_equal(a, c), task


def test_same_seed_same_trajectory():
    envs = [DMCPixels("cheetah_run", seed=5, image_size=32) for _ in range(2)]
    obs = [e.reset().observation for e in envs]
    np.testing.assert_array_equal(*obs)
    rng = np.random.default_rng(2)
    for _ in range(3):
        action = rng.uniform(-1, 1, envs[0].action_shape).astype(np.float32)
        a, b = (e.step(action) for e in envs)
        np.testing.assert_array_equal(a.observation, b.observation)
        assert a.reward == b.reward


def test_wrong_action_shape_raises():
    env = DMCPixels("cartpole_swingup", seed=0)  # action shape (1,)
    env.reset()
    for shape in [(), (2,), (1, 1), (6,)]:
        with pytest.raises(ValueError, match="shape"):
            env.step(np.zeros(shape, dtype=np.float32))
    # a correct action still works afterwards
    assert env.step(np.zeros(1, dtype=np.float32)).observation.shape == (9, 84, 84)


def test_action_repeat_stops_at_episode_end(monkeypatch):
    """An episode of 5 frames with action repeat 2 is 3 env steps; the last one holds a single frame."""
    load = suite.load

    def short_load(domain, task, task_kwargs=None, **kwargs):
        return load(domain, task, task_kwargs={**(task_kwargs or {}), "time_limit": 0.125}, **kwargs)

    monkeypatch.setattr(suite, "load", short_load)
    env = DMCPixels("walker_walk", seed=4, action_repeat=2, image_size=32)
    raw = short_load("walker", "walk", task_kwargs={"random": 4})
    env.reset()
    raw.reset()
    rng = np.random.default_rng(3)
    actions = [rng.uniform(-1, 1, env.action_shape).astype(np.float32) for _ in range(3)]
    raw_rewards = [raw.step(a).reward for a in (actions[0], actions[0], actions[1], actions[1], actions[2])]
    steps = [env.step(a) for a in actions]
    assert [ts.last for ts in steps] == [False, False, True]
    assert raw.step(actions[2]).first()  # the raw env had ended too and auto-resets
    assert steps[0].reward == pytest.approx(raw_rewards[0] + raw_rewards[1], rel=1e-12)
    assert steps[1].reward == pytest.approx(raw_rewards[2] + raw_rewards[3], rel=1e-12)
    assert steps[2].reward == pytest.approx(raw_rewards[4], rel=1e-12)
    assert env.physics.data.time == pytest.approx(0.125)


def test_split_task_name():
    assert split_task_name("cartpole_swingup") == ("cartpole", "swingup")
    assert split_task_name("walker_run") == ("walker", "run")
    assert split_task_name("ball_in_cup_catch") == ("ball_in_cup", "catch")
    assert split_task_name("point_mass_easy") == ("point_mass", "easy")
    for name in PAPER_TASKS:
        domain, task = split_task_name(name)
        assert (domain, task) in suite.ALL_TASKS
        assert f"{domain}_{task}" == name


@pytest.mark.parametrize("name", ["cartpole_swingdown", "walker", "", "quadruped-walk"])
def test_split_task_name_unknown_raises_naming_it(name):
    with pytest.raises(ValueError) as info:
        split_task_name(name)
    assert repr(name) in str(info.value)


def test_unknown_task_in_constructor_raises():
    with pytest.raises(ValueError, match="not_a_task"):
        DMCPixels("not_a_task", seed=0)


def test_task_configs_are_the_nine_paper_tasks_and_the_learning_checks_own():
    names = {OmegaConf.load(path).name for path in TASK_FILES}
    assert len(TASK_FILES) == 11
    assert names == set(PAPER_TASKS) | {"reacher_dense", "point_mass_dense"}  # envs/check_tasks.py
    for path in TASK_FILES:
        assert OmegaConf.load(path).name == path.stem


@pytest.mark.parametrize("path", TASK_FILES, ids=[p.stem for p in TASK_FILES])
def test_task_config_builds_env(path):
    cfg = OmegaConf.load(path)
    env = DMCPixels(cfg.name, seed=1, action_repeat=cfg.action_repeat, camera_id=cfg.camera_id)
    domain, task = split_task_name(cfg.name)
    spec = check_tasks.load(domain, task, task_kwargs={"random": 1}).action_spec()
    assert env.action_shape == spec.shape
    assert env.action_repeat == cfg.action_repeat
    assert env.camera_id == cfg.camera_id
    ts = env.reset()
    _check_timestep_arrays(ts, env)
    assert ts.first
    zero = np.zeros(env.action_shape, dtype=np.float32)
    for _ in range(2):
        ts = env.step(zero)
        _check_timestep_arrays(ts, env)
        assert not ts.first and not ts.last
        assert np.isfinite(ts.reward) and ts.reward >= 0.0
        assert ts.discount == 1.0
    # the newest frame is what the configured camera sees now
    np.testing.assert_array_equal(ts.frame, _render(env))
    assert env.physics.data.time == pytest.approx(2 * cfg.action_repeat * env._env.control_timestep())


def test_quadruped_camera_2_differs_from_camera_0():
    cfg = OmegaConf.load(TASK_DIR / "quadruped_walk.yaml")
    assert cfg.camera_id == 2
    env = DMCPixels("quadruped_walk", seed=1, camera_id=cfg.camera_id)
    ts = env.reset()
    cam0 = env.physics.render(height=84, width=84, camera_id=0).transpose(2, 0, 1)
    assert not np.array_equal(ts.frame, cam0)


def test_step_after_last_requires_reset():
    env = DMCPixels("cartpole_swingup", seed=0, action_repeat=2)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(1, dtype=np.float32))


def test_render_effects_map_to_dm_control_flags():
    assert RenderEffects().flag_overrides() == {}
    cheap = RenderEffects(shadows=False, reflections=False, multisampling=False)
    assert cheap.flag_overrides() == {"shadow": False, "reflection": False}
    assert RenderEffects(skybox=False).flag_overrides() == {"skybox": False}


@pytest.mark.parametrize(
    "effects",
    [
        RenderEffects(shadows=False),
        RenderEffects(reflections=False),
        RenderEffects(skybox=False),
        RenderEffects(multisampling=False),
    ],
    ids=["shadows", "reflections", "skybox", "multisampling"],
)
def test_each_cheaper_render_setting_changes_the_pixels_not_the_physics(effects):
    """Switching an effect off is not free: the observation differs (the documented caveat)."""
    full = DMCPixels("walker_walk", seed=2)
    cheap = DMCPixels("walker_walk", seed=2, render=effects)
    assert cheap.physics.model.vis.quality.offsamples == (4 if effects.multisampling else 0)
    a, b = full.reset(), cheap.reset()
    action = np.full(full.action_shape, 0.3, dtype=np.float32)
    for _ in range(3):
        a, b = full.step(action), cheap.step(action)
    np.testing.assert_array_equal(full.physics.data.qpos, cheap.physics.data.qpos)
    assert a.reward == b.reward
    assert b.frame.shape == a.frame.shape and b.frame.std() > 0
    assert not np.array_equal(a.frame, b.frame)


def test_actions_are_rescaled_to_each_actuators_bounds_on_quadruped_walk():
    """The policy's -1, +1 and 0 reach MuJoCo as each actuator's minimum, maximum and midpoint.

    quadruped_walk mixes actuator ranges ([-1, 1], [-1, 1.1], [-0.8, 0.8]); the applied control is
    read back from the simulator (data.ctrl), the bounds from the model's ctrlrange.
    """
    env = DMCPixels("quadruped_walk", seed=0, action_repeat=1, image_size=32)
    low, high = env.physics.model.actuator_ctrlrange.T.copy()
    assert len(set(zip(low.round(3), high.round(3), strict=True))) >= 3  # not all [-1, 1]
    env.reset()
    for unit, expected in [(-1.0, low), (1.0, high), (0.0, (low + high) / 2)]:
        ts = env.step(np.full(env.action_shape, unit, dtype=np.float32))
        np.testing.assert_allclose(env.physics.data.ctrl, expected, rtol=0, atol=1e-6)
        np.testing.assert_array_equal(ts.action, np.full(env.action_shape, unit, dtype=np.float32))
    with pytest.raises(ValueError, match=r"\[-1, 1\]"):
        env.step(np.full(env.action_shape, 1.5, dtype=np.float32))


CHEAP = RenderEffects(shadows=False, reflections=False, multisampling=False)


def _play_to_the_end(env: DMCPixels, actions: np.ndarray) -> tuple[list[float], list[np.ndarray]]:
    """Step ``actions`` (cycled) until the episode ends: each step's reward and observation."""
    rewards, observations = [], []
    step = 0
    while True:
        ts = env.step(actions[step % len(actions)])
        rewards.append(ts.reward)
        observations.append(ts.observation)
        step += 1
        if ts.last:
            return rewards, observations


# RK4 (cartpole) and Euler (walker): dm_control's step expects different mjData fields current
@pytest.mark.parametrize("task", ["cartpole_swingup", "walker_walk"])
def test_a_restored_snapshot_continues_the_episode_bit_for_bit(task):
    """Branch an episode mid-way, play another action sequence to the end, go back and replay the
    first: the same rewards and frames bit for bit, and the episode ends at the same step (the time
    limit counts from the episode's start, not from the restore)."""
    env = DMCPixels(task, seed=3, image_size=16, render=CHEAP)
    rng = np.random.default_rng(0)
    shape = (50, *env.action_shape)
    env.reset()
    for action in rng.uniform(-1, 1, size=shape).astype(np.float32):
        env.step(action)
    snap = env.snapshot()
    first, other = (rng.uniform(-1, 1, size=shape).astype(np.float32) for _ in range(2))
    rewards, observations = _play_to_the_end(env, first)
    assert len(rewards) == 500 - 50  # both tasks: 1000 frames at action repeat 2
    env.restore(snap)
    other_rewards, _ = _play_to_the_end(env, other)
    assert len(other_rewards) == len(rewards) and other_rewards != rewards
    env.restore(snap)
    again_rewards, again_observations = _play_to_the_end(env, first)
    assert again_rewards == rewards
    for a, b in zip(again_observations, observations, strict=True):
        np.testing.assert_array_equal(a, b)


def test_snapshot_restores_the_frame_stack_of_its_step():
    env = DMCPixels("cartpole_swingup", seed=1, image_size=16, render=CHEAP)
    env.reset()
    ts = env.step(np.ones(1, np.float32))
    snap = env.snapshot()
    for _ in range(3):
        env.step(-np.ones(1, np.float32))
    env.restore(snap)
    np.testing.assert_array_equal(env._stack(), ts.observation)


def test_snapshot_outside_an_episode_raises():
    env = DMCPixels("cartpole_swingup", seed=1, image_size=16, render=CHEAP)
    with pytest.raises(RuntimeError, match="snapshot\\(\\) outside an episode"):
        env.snapshot()
