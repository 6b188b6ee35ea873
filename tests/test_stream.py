import itertools

import lightning as L
import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from shiftnorm.config.validate import min_seed_frames, steps_at_first_update
from shiftnorm.data.stream import OnlineStream
from shiftnorm.envs.dmc import DMCPixels, RenderEffects
from shiftnorm.replay.sampler import NStepSampler
from shiftnorm.replay.storage import FrameRingStorage
from shiftnorm.train import build


def _stream(
    policy, *, action_repeat=2, update_every_steps=2, num_seed_frames=40, budget=10_000, eval_every=0, nstep=3
):
    # cheap pixels (~5 ms a step, 33 with every effect on): the schedule is tested, not the picture
    cheap = RenderEffects(shadows=False, reflections=False, multisampling=False)
    env = DMCPixels("cartpole_swingup", seed=0, action_repeat=action_repeat, render=cheap)
    eval_env = DMCPixels("cartpole_swingup", seed=1, action_repeat=action_repeat, render=cheap)
    storage = FrameRingStorage(1000, (3, 84, 84), env.action_shape)
    return OnlineStream(
        env,
        eval_env,
        storage,
        NStepSampler(nstep, 0.99, 3),
        policy,
        batch_size=4,
        num_train_frames=budget,
        num_seed_frames=num_seed_frames,
        update_every_steps=update_every_steps,
        eval_every_frames=eval_every,
        num_eval_episodes=1,
        seed=0,
    )


def _zero_policy(obs, env_step, eval_mode):
    assert obs.shape == (9, 84, 84) and obs.dtype == np.uint8
    return np.zeros(1, dtype=np.float32)


def test_frames_advance_by_update_every_steps_times_action_repeat():
    for action_repeat, update_every in [(2, 2), (4, 3)]:
        stream = _stream(_zero_policy, action_repeat=action_repeat, update_every_steps=update_every)
        batches = list(itertools.islice(iter(stream), 4))
        frames = [b.frames for b in batches]
        block = update_every * action_repeat
        assert np.all(np.diff(frames) == block)
        # the first batch comes from the first block that starts at or after num_seed_frames
        first_block_start = -(-40 // block) * block
        assert frames[0] == first_block_start + block
        assert all(b.env_steps * action_repeat == b.frames for b in batches)
        # every collected step is in the replay (+1 for the reset step)
        assert stream.storage.num_added == stream.env_steps + 1


def test_batch_tensors():
    batch = next(iter(_stream(_zero_policy)))
    assert batch.obs.dtype == torch.uint8 and batch.obs.shape == (4, 9, 84, 84)
    assert batch.next_obs.shape == (4, 9, 84, 84)
    assert batch.action.dtype == torch.float32 and batch.action.shape == (4, 1)
    assert batch.reward.shape == (4, 1) and batch.discount.shape == (4, 1)
    torch.testing.assert_close(batch.discount, torch.full((4, 1), 0.99**3))


def test_stream_stops_at_frame_budget_and_policy_sees_env_steps():
    seen = []

    def policy(obs, env_step, eval_mode):
        seen.append((env_step, eval_mode))
        return np.zeros(1, dtype=np.float32)

    stream = _stream(policy, budget=60, num_seed_frames=40)
    batches = list(stream)
    assert stream.frames == 60
    assert [b.frames for b in batches] == [44, 48, 52, 56, 60]
    assert [s for s, _ in seen] == list(range(30))  # one act per env step, told the step
    assert not any(e for _, e in seen)


@pytest.mark.system
def test_evaluation_schedule_and_records():
    calls = []

    def policy(obs, env_step, eval_mode):
        calls.append(eval_mode)
        return np.zeros(1, dtype=np.float32)

    stream = _stream(policy, budget=48, num_seed_frames=40, eval_every=40)
    batches = list(stream)
    evals = [e for b in batches for e in b.evals]
    assert [e.frame for e in evals] == [0, 40]
    assert all(e.episode_length_frames == 1000 for e in evals)  # a cartpole episode is 1000 frames
    assert sum(calls) == 2 * 500  # two eval episodes of 500 deterministic steps
    assert all(0 <= e.episode_reward <= 1000 for e in evals)


def test_training_step_pulls_its_own_batch_so_the_policy_does_not_lag(tiny_cfg):
    """Each block after the seed frames is collected after every earlier batch's update."""
    cfg = tiny_cfg.copy()
    cfg.task.num_train_frames = 440
    cfg.eval_every_frames = 0
    agent, stream = build(cfg)
    updates_seen = []
    act = agent.act

    def recording_act(obs, env_step, eval_mode):
        trainer = agent._trainer
        updates_seen.append((env_step, trainer.global_step // 3 if trainer is not None else 0))
        return act(obs, env_step, eval_mode)

    stream.policy = recording_act
    trainer = L.Trainer(max_epochs=1, logger=False, enable_checkpointing=False, enable_progress_bar=False)
    trainer.fit(agent, DataLoader(stream, batch_size=None))
    assert trainer.global_step == 3 * 10  # (440 - 400) / 4 updates, 3 optimizer steps each
    seed_steps = cfg.agent.loop.num_seed_frames // cfg.task.action_repeat
    for env_step, updates in updates_seen:
        if env_step >= seed_steps:
            # the block starting at env step s is preceded by (s - seed_steps) / 2 updates
            assert updates == (env_step - seed_steps) // 2, (env_step, updates)


@pytest.mark.parametrize(
    ("action_repeat", "update_every", "nstep"), [(2, 1, 3), (2, 2, 3), (4, 1, 5), (8, 3, 10)]
)
def test_seed_frames_the_validation_allows_are_exactly_those_whose_first_update_draws(
    action_repeat, update_every, nstep
):
    """The config check (shiftnorm.config.validate) against the real stream and sampler: at its minimum the
    first batch is drawn after the predicted number of steps; one env step fewer and it cannot be."""
    least = min_seed_frames(nstep, update_every, action_repeat)
    stream = _stream(
        _zero_policy,
        action_repeat=action_repeat,
        update_every_steps=update_every,
        num_seed_frames=least,
        nstep=nstep,
    )
    first = next(iter(stream))
    assert first.env_steps == steps_at_first_update(least, update_every, action_repeat) >= nstep
    if least >= action_repeat:
        short = _stream(
            _zero_policy,
            action_repeat=action_repeat,
            update_every_steps=update_every,
            num_seed_frames=least - action_repeat,
            nstep=nstep,
        )
        with pytest.raises(ValueError, match="too few"):
            next(iter(short))
