"""FrameRingStorage + NStepSampler against a brute-force DrQ-v2 reference kept in this file.

The reference records episodes as plain lists of time steps ``(frame, action, reward, discount)`` (the
first with zero action, reward 0, discount 1, as DrQ-v2 stores them) and builds the transition that
starts at step j of an episode (j = 0 .. len-1-n) exactly like DrQ-v2's ``ReplayBuffer._sample`` with
``idx = j + 1``:

  obs      = frames [j-k+1 .. j], clamped at the episode's first frame
  action   = action of step j+1
  reward   = sum_{i<n} gamma^i * prod_{m<i} d_{j+1+m} * r_{j+1+i}
  discount = gamma^n * prod_{i<n} d_{j+1+i}
  next_obs = the stack at j+n

Frames are tiny (3, 5, 5) and encode (episode, step, position) in their three channels, so stacks can
be decoded in failure messages.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
import torch

from shiftnorm.replay.sampler import NStepSampler, TransitionArrays
from shiftnorm.replay.storage import FrameRingStorage

FRAME_SHAPE = (3, 5, 5)
ACTION_DIM = 2
GAMMA = 0.99


# ----------------------------------------------------------------------------- reference


def make_frame(episode: int, step: int, position: int) -> np.ndarray:
    frame = np.empty(FRAME_SHAPE, dtype=np.uint8)
    frame[0] = episode % 256
    frame[1] = step % 256
    frame[2] = position % 256
    return frame


def decode(stack: np.ndarray) -> list[tuple[int, int]]:
    """(episode, step) of every frame in a (3k, H, W) stack, oldest first."""
    return [(int(stack[c, 0, 0]), int(stack[c + 1, 0, 0])) for c in range(0, stack.shape[0], 3)]


def make_steps(lengths: list[int], seed: int, partial_last: int | None = None):
    """Time steps of episodes with the given lengths, as (frame, action, reward, discount, first).

    Rewards are random; discounts mostly 1 with some 0.5, 0.9 and 0 to exercise the products.
    ``partial_last`` appends an unfinished episode of that many steps.
    """
    rng = np.random.default_rng(seed)
    steps = []
    position = 0
    all_lengths = list(lengths) + ([partial_last] if partial_last else [])
    for episode, length in enumerate(all_lengths):
        for step in range(length):
            frame = make_frame(episode, step, position)
            if step == 0:
                action = np.zeros(ACTION_DIM, dtype=np.float32)
                reward, discount = 0.0, 1.0
            else:
                action = rng.uniform(-1, 1, ACTION_DIM).astype(np.float32)
                reward = float(np.float32(rng.uniform(0, 1)))
                discount = float(rng.choice([1.0, 1.0, 1.0, 0.5, 0.9, 0.0]))
            steps.append((frame, action, reward, discount, step == 0))
            position += 1
    return steps


class ReferenceReplay:
    """Plain-list replay: every time step ever added, grouped by episode."""

    def __init__(self, nstep: int, gamma: float, frame_stack: int) -> None:
        self.n, self.gamma, self.k = nstep, gamma, frame_stack
        self.episodes: list[list[tuple[np.ndarray, np.ndarray, float, float]]] = []
        self.episode_start: list[int] = []  # logical position of each episode's first step
        self.where: list[tuple[int, int]] = []  # logical position -> (episode, step)

    def add(self, frame, action, reward, discount, first) -> None:
        if first:
            self.episodes.append([])
            self.episode_start.append(len(self.where))
        step = (frame.copy(), np.asarray(action, np.float32).copy(), float(np.float32(reward)), discount)
        self.episodes[-1].append(step)
        self.where.append((len(self.episodes) - 1, len(self.episodes[-1]) - 1))

    @property
    def num_added(self) -> int:
        return len(self.where)

    def _stack_steps(self, j: int) -> list[int]:
        return [max(j - back, 0) for back in range(self.k - 1, -1, -1)]

    def stack(self, e: int, j: int) -> np.ndarray:
        return np.concatenate([self.episodes[e][s][0] for s in self._stack_steps(j)], axis=0)

    def read_positions(self, e: int, j: int) -> list[int]:
        """Every logical position the transition at (e, j) reads."""
        steps = self._stack_steps(j) + self._stack_steps(j + self.n) + list(range(j + 1, j + self.n + 1))
        return [self.episode_start[e] + s for s in steps]

    def transition(self, e: int, j: int):
        ep, n, gamma = self.episodes[e], self.n, self.gamma
        reward = 0.0
        for i in range(n):
            weight = gamma**i * np.prod([ep[j + 1 + m][3] for m in range(i)])
            reward += weight * ep[j + 1 + i][2]
        discount = gamma**n * np.prod([ep[j + 1 + i][3] for i in range(n)])
        return self.stack(e, j), ep[j + 1][1], reward, discount, self.stack(e, j + n)

    def valid_positions(self, oldest: int) -> list[int]:
        """Positions of complete n-step transitions none of whose frames is older than ``oldest``."""
        valid = []
        for p, (e, j) in enumerate(self.where):
            if j + self.n >= len(self.episodes[e]):  # next_obs not (yet) in this episode
                continue
            if min(self.read_positions(e, j)) < oldest:  # reads an evicted time step
                continue
            valid.append(p)
        return valid

    def gather(self, positions) -> TransitionArrays:
        rows = [self.transition(*self.where[p]) for p in positions]
        obs, action, reward, discount, next_obs = zip(*rows, strict=True)
        return TransitionArrays(
            obs=np.stack(obs),
            action=np.stack(action),
            reward=np.array(reward, dtype=np.float64)[:, None],
            discount=np.array(discount, dtype=np.float64)[:, None],
            next_obs=np.stack(next_obs),
        )


def fill(storage: FrameRingStorage, reference: ReferenceReplay, steps) -> None:
    for frame, action, reward, discount, first in steps:
        storage.add(frame, action, reward, discount, first)
        reference.add(frame, action, reward, discount, first)


def assert_matches_reference(got: TransitionArrays, ref: TransitionArrays, positions) -> None:
    assert got.obs.dtype == np.uint8 and got.next_obs.dtype == np.uint8
    assert got.action.dtype == np.float32
    assert got.reward.dtype == np.float32 and got.discount.dtype == np.float32
    assert got.obs.shape == ref.obs.shape
    assert got.next_obs.shape == ref.next_obs.shape
    assert got.action.shape == ref.action.shape
    assert got.reward.shape == ref.reward.shape == (len(positions), 1)
    assert got.discount.shape == ref.discount.shape == (len(positions), 1)
    for b, p in enumerate(positions):
        assert decode(got.obs[b]) == decode(ref.obs[b]), f"obs at position {p}"
        assert decode(got.next_obs[b]) == decode(ref.next_obs[b]), f"next_obs at position {p}"
    np.testing.assert_array_equal(got.obs, ref.obs)
    np.testing.assert_array_equal(got.next_obs, ref.next_obs)
    np.testing.assert_array_equal(got.action, ref.action)
    np.testing.assert_allclose(got.reward, ref.reward, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(got.discount, ref.discount, rtol=1e-5, atol=1e-7)


def valid_mask(sampler: NStepSampler, storage: FrameRingStorage, positions) -> list[bool]:
    """``valid`` queried one position at a time, as np.array([p])."""
    out = []
    for p in positions:
        mask = sampler.valid(storage, np.array([p]))
        assert mask.shape == (1,) and mask.dtype == bool
        out.append(bool(mask[0]))
    return out


def check_against_reference(sampler, storage, reference) -> list[int]:
    """valid() for every position around the stored range, and gather() of all valid ones."""
    expected = reference.valid_positions(storage.oldest)
    probe = range(storage.oldest - 6, storage.num_added + 4)
    got = [p for p, ok in zip(probe, valid_mask(sampler, storage, probe), strict=True) if ok]
    assert got == expected
    # the vectorized call agrees with the one-at-a-time calls
    np.testing.assert_array_equal(
        sampler.valid(storage, np.array(list(probe))), np.isin(np.array(list(probe)), expected)
    )
    if expected:
        positions = np.array(expected)
        assert_matches_reference(sampler.gather(storage, positions), reference.gather(expected), expected)
    return expected


NK = [(3, 3), (1, 3), (2, 1), (5, 2)]  # (nstep, frame_stack)
LENGTHS = [1, 2, 3, 4, 5, 9, 17, 3, 12, 6]  # 62 steps; 1..3 are too short for 3-step transitions


# ----------------------------------------------------------------------------- tests


def test_reference_matches_hand_computed_transition():
    """Sanity of the reference itself (and of the sampler) on numbers worked out by hand."""
    reference = ReferenceReplay(nstep=3, gamma=0.5, frame_stack=3)
    storage = FrameRingStorage(10, FRAME_SHAPE, (ACTION_DIM,))
    rewards, discounts = [0.0, 1.0, 2.0, 4.0, 8.0], [1.0, 1.0, 0.5, 1.0, 0.5]
    for s in range(5):
        action = np.full(ACTION_DIM, s, dtype=np.float32)
        args = (make_frame(0, s, s), action, rewards[s], discounts[s], s == 0)
        reference.add(*args)
        storage.add(*args)
    sampler = NStepSampler(nstep=3, discount=0.5, frame_stack=3)
    assert reference.valid_positions(0) == [0, 1]
    assert valid_mask(sampler, storage, range(5)) == [True, True, False, False, False]
    got = sampler.gather(storage, np.array([0, 1]))
    # j=0: r1 + g d1 r2 + g^2 d1 d2 r3 = 1 + 0.5*2 + 0.25*0.5*4 = 2.5; discount g^3 d1 d2 d3 = 0.0625
    # j=1: r2 + g d2 r3 + g^2 d2 d3 r4 = 2 + 0.5*0.5*4 + 0.25*0.5*8 = 4.0; discount 0.125*0.5*0.5
    np.testing.assert_allclose(got.reward[:, 0], [2.5, 4.0])
    np.testing.assert_allclose(got.discount[:, 0], [0.0625, 0.03125])
    np.testing.assert_array_equal(got.action, [[1, 1], [2, 2]])
    assert decode(got.obs[0]) == [(0, 0), (0, 0), (0, 0)]
    assert decode(got.next_obs[0]) == [(0, 1), (0, 2), (0, 3)]
    assert decode(got.obs[1]) == [(0, 0), (0, 0), (0, 1)]
    assert decode(got.next_obs[1]) == [(0, 2), (0, 3), (0, 4)]
    ref = reference.gather([0, 1])
    np.testing.assert_allclose(ref.reward[:, 0], [2.5, 4.0])
    np.testing.assert_allclose(ref.discount[:, 0], [0.0625, 0.03125])


@pytest.mark.parametrize(("nstep", "frame_stack"), NK)
def test_valid_and_gather_match_reference_without_wraparound(nstep, frame_stack):
    reference = ReferenceReplay(nstep, GAMMA, frame_stack)
    storage = FrameRingStorage(1000, FRAME_SHAPE, (ACTION_DIM,))
    sampler = NStepSampler(nstep, GAMMA, frame_stack)
    fill(storage, reference, make_steps(LENGTHS, seed=nstep * 10 + frame_stack))
    assert storage.num_added == sum(LENGTHS) == 62
    assert len(storage) == 62 and storage.oldest == 0
    valid = check_against_reference(sampler, storage, reference)
    # one transition per step j = 0 .. len-1-n of every episode
    assert len(valid) == sum(max(length - nstep, 0) for length in LENGTHS)
    if nstep == 3:
        assert len(valid) == 0 + 0 + 0 + 1 + 2 + 6 + 14 + 0 + 9 + 3 == 35
    # the data really exercises the discount bookkeeping
    stored = storage.discounts[: storage.num_added]
    assert (stored == 0.5).any() and (stored == 0.0).any()


@pytest.mark.parametrize("capacity", [37, 11, 4])
@pytest.mark.parametrize(("nstep", "frame_stack"), NK)
def test_ring_wraparound_excludes_evicted_frames(capacity, nstep, frame_stack):
    lengths = [8, 3, 15, 2, 11, 20, 1, 9, 14, 18]  # 101 steps
    reference = ReferenceReplay(nstep, GAMMA, frame_stack)
    storage = FrameRingStorage(capacity, FRAME_SHAPE, (ACTION_DIM,))
    sampler = NStepSampler(nstep, GAMMA, frame_stack)
    excluded_by_eviction = 0
    for added, step in enumerate(make_steps(lengths, seed=capacity + nstep), start=1):
        fill(storage, reference, [step])
        assert storage.num_added == added
        assert len(storage) == min(added, capacity)
        assert storage.oldest == max(0, added - capacity)
        valid = check_against_reference(sampler, storage, reference)
        # positions whose own step is still stored and whose episode holds n more steps, but whose
        # obs stack reaches back to an evicted frame
        complete = [
            p
            for p in range(storage.oldest, added)
            if reference.where[p][1] + nstep < len(reference.episodes[reference.where[p][0]])
        ]
        excluded_by_eviction += len(set(complete) - set(valid))
    assert storage.num_added == 101
    assert len(storage) == capacity
    assert storage.oldest == 101 - capacity
    if frame_stack > 1 and capacity > nstep:
        assert excluded_by_eviction > 0  # the eviction rule was exercised, not just the episode rule


@pytest.mark.parametrize(("nstep", "frame_stack"), NK)
def test_unfinished_last_episode(nstep, frame_stack):
    lengths = [7, 10]
    reference = ReferenceReplay(nstep, GAMMA, frame_stack)
    storage = FrameRingStorage(200, FRAME_SHAPE, (ACTION_DIM,))
    sampler = NStepSampler(nstep, GAMMA, frame_stack)
    steps = make_steps(lengths, seed=5, partial_last=12)
    fill(storage, reference, steps[: sum(lengths)])
    start = storage.num_added  # the unfinished episode begins here
    finished = check_against_reference(sampler, storage, reference)
    for t in range(12):  # t: index of the newest step of the unfinished episode
        fill(storage, reference, [steps[start + t]])
        valid = check_against_reference(sampler, storage, reference)
        current = [p - start for p in valid if p >= start]
        # steps j whose next_obs (step j+n) is already written, and no others
        assert current == list(range(max(t + 1 - nstep, 0)))
        assert [p for p in valid if p < start] == finished
        # the newest n positions never are valid
        assert not sampler.valid(storage, np.arange(storage.num_added - nstep, storage.num_added)).any()
    # a new episode starting does not make the unfinished one's tail valid across the boundary
    before = check_against_reference(sampler, storage, reference)
    fill(storage, reference, make_steps([1], seed=6))  # first=True
    assert check_against_reference(sampler, storage, reference) == before


def _wrapped_storage(nstep=3, frame_stack=3, capacity=37):
    lengths = [8, 3, 15, 2, 11, 20, 1, 9, 14, 18]
    reference = ReferenceReplay(nstep, GAMMA, frame_stack)
    storage = FrameRingStorage(capacity, FRAME_SHAPE, (ACTION_DIM,))
    fill(storage, reference, make_steps(lengths, seed=0))
    return storage, reference, NStepSampler(nstep, GAMMA, frame_stack)


def test_sample_positions_only_valid_and_uniform():
    storage, reference, sampler = _wrapped_storage()
    valid = reference.valid_positions(storage.oldest)
    candidates = range(storage.oldest, storage.num_added - sampler.nstep)
    # 101 steps, capacity 37: positions 64..100 are stored. Episode 7 (60..68) has steps 4..8 left, whose
    # 3-step transitions (j <= 5) read evicted frames; episodes 8 (69..82) and 9 (83..100) give 11 + 15.
    assert storage.oldest == 64
    assert valid == list(range(69, 80)) + list(range(83, 98))
    assert len(candidates) == 34  # rejection has something to reject
    rng = np.random.default_rng(0)
    batches = [sampler.sample_positions(storage, 128, rng) for _ in range(400)]
    for batch in batches:
        assert batch.shape == (128,)
        assert np.issubdtype(batch.dtype, np.integer)
    draws = np.concatenate(batches)
    assert set(draws.tolist()) == set(valid)
    counts = np.array([(draws == p).sum() for p in valid])
    expected = len(draws) / len(valid)  # 51200 / 26 ~ 1969, sd ~ 44
    assert counts.min() > 0.85 * expected and counts.max() < 1.15 * expected
    chi2 = ((counts - expected) ** 2 / expected).sum()
    dof = len(valid) - 1
    assert chi2 < dof + 6 * np.sqrt(2 * dof), chi2
    # seeded: the same generator state gives the same positions
    a = sampler.sample_positions(storage, 64, np.random.default_rng(3))
    b = sampler.sample_positions(storage, 64, np.random.default_rng(3))
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("frame_stack", [3, 1])
def test_sample_shapes_dtypes_and_values(frame_stack):
    frame_shape, action_shape = (3, 6, 7), (4,)  # H != W catches a transposed gather
    storage = FrameRingStorage(50, frame_shape, action_shape)
    rng = np.random.default_rng(1)
    for step in range(80):
        first = step % 16 == 0
        frame = rng.integers(0, 256, frame_shape, dtype=np.uint8)
        action = np.zeros(4, np.float32) if first else rng.uniform(-1, 1, 4).astype(np.float32)
        storage.add(frame, action, 0.0 if first else 1.0, 1.0, first)
    sampler = NStepSampler(nstep=3, discount=0.9, frame_stack=frame_stack)
    batch = sampler.sample(storage, 16, np.random.default_rng(2))
    assert batch.obs.dtype == np.uint8 and batch.obs.shape == (16, 3 * frame_stack, 6, 7)
    assert batch.next_obs.dtype == np.uint8 and batch.next_obs.shape == (16, 3 * frame_stack, 6, 7)
    assert batch.action.dtype == np.float32 and batch.action.shape == (16, 4)
    assert batch.reward.dtype == np.float32 and batch.reward.shape == (16, 1)
    assert batch.discount.dtype == np.float32 and batch.discount.shape == (16, 1)
    # all rewards 1 and discounts 1: the 3-step return is 1 + 0.9 + 0.81 and the discount 0.9^3
    np.testing.assert_allclose(batch.reward, 2.71, rtol=1e-6)
    np.testing.assert_allclose(batch.discount, 0.729, rtol=1e-6)
    # sample == gather(sample_positions) for the same generator state
    positions = sampler.sample_positions(storage, 16, np.random.default_rng(2))
    again = sampler.gather(storage, positions)
    np.testing.assert_array_equal(batch.obs, again.obs)
    np.testing.assert_array_equal(batch.next_obs, again.next_obs)
    np.testing.assert_array_equal(batch.action, again.action)
    # newest frame of obs is the frame stored at the position; action is the one stored after it
    np.testing.assert_array_equal(batch.obs[:, -3:], storage.frames[positions % 50])
    np.testing.assert_array_equal(batch.next_obs[:, -3:], storage.frames[(positions + 3) % 50])
    np.testing.assert_array_equal(batch.action, storage.actions[(positions + 1) % 50])


def test_sample_values_match_reference_after_wraparound():
    storage, reference, sampler = _wrapped_storage()
    rng = np.random.default_rng(4)
    positions = sampler.sample_positions(storage, 256, np.random.default_rng(4))
    batch = sampler.sample(storage, 256, rng)
    assert_matches_reference(batch, reference.gather(positions.tolist()), positions.tolist())


def test_add_non_first_step_to_empty_storage_raises():
    storage = FrameRingStorage(10, FRAME_SHAPE, (ACTION_DIM,))
    with pytest.raises(ValueError, match=re.escape("must start an episode (first=True)")):
        storage.add(make_frame(0, 1, 0), np.ones(ACTION_DIM, np.float32), 1.0, 1.0, first=False)
    assert storage.num_added == 0 and len(storage) == 0
    storage.add(make_frame(0, 0, 0), np.zeros(ACTION_DIM, np.float32), 0.0, 1.0, first=True)
    storage.add(make_frame(0, 1, 1), np.ones(ACTION_DIM, np.float32), 1.0, 1.0, first=False)
    assert storage.num_added == 2
    np.testing.assert_array_equal(storage.episode_steps[:2], [0, 1])


@pytest.mark.parametrize("capacity", [0, -1, -100])
def test_capacity_below_one_raises(capacity):
    with pytest.raises(ValueError, match=">= 1"):
        FrameRingStorage(capacity, FRAME_SHAPE, (ACTION_DIM,))


def test_capacity_one_is_allowed():
    storage = FrameRingStorage(1, FRAME_SHAPE, (ACTION_DIM,))
    for s in range(3):
        storage.add(make_frame(0, s, s), np.zeros(ACTION_DIM, np.float32), 0.0, 1.0, s == 0)
    assert len(storage) == 1 and storage.oldest == 2
    np.testing.assert_array_equal(storage.frames[0], make_frame(0, 2, 2))


def test_nstep_below_one_raises():
    with pytest.raises(ValueError, match="nstep"):
        NStepSampler(nstep=0, discount=0.99, frame_stack=3)


@pytest.mark.parametrize("num_steps", [0, 1, 3])
def test_sampling_too_few_steps_raises(num_steps):
    storage = FrameRingStorage(10, FRAME_SHAPE, (ACTION_DIM,))
    for s in range(num_steps):
        storage.add(make_frame(0, s, s), np.zeros(ACTION_DIM, np.float32), 0.0, 1.0, s == 0)
    sampler = NStepSampler(nstep=3, discount=0.99, frame_stack=3)
    with pytest.raises(ValueError, match=f"holds {num_steps} steps: too few for 3-step"):
        sampler.sample(storage, 4, np.random.default_rng(0))


def test_exactly_one_transition_is_sampled_every_time():
    storage = FrameRingStorage(10, FRAME_SHAPE, (ACTION_DIM,))
    for s in range(4):  # n + 1 steps of one episode: the single transition at position 0
        storage.add(make_frame(0, s, s), np.full(ACTION_DIM, s, np.float32), float(s), 1.0, s == 0)
    sampler = NStepSampler(nstep=3, discount=0.5, frame_stack=3)
    positions = sampler.sample_positions(storage, 5, np.random.default_rng(0))
    np.testing.assert_array_equal(positions, [0] * 5)
    batch = sampler.gather(storage, positions)
    np.testing.assert_allclose(batch.reward, 1 + 0.5 * 2 + 0.25 * 3)
    np.testing.assert_allclose(batch.discount, 0.125)
    np.testing.assert_array_equal(batch.action, np.ones((5, ACTION_DIM)))


def test_sampling_without_any_complete_transition_raises():
    """Plenty of steps, but every episode is shorter than n+1."""
    storage = FrameRingStorage(100, FRAME_SHAPE, (ACTION_DIM,))
    for frame, action, reward, discount, first in make_steps([3, 2, 3, 1, 3, 3], seed=0):
        storage.add(frame, action, reward, discount, first)
    sampler = NStepSampler(nstep=3, discount=0.99, frame_stack=3, max_rounds=4)
    assert not sampler.valid(storage, np.arange(storage.num_added)).any()
    msg = "could not find enough valid transitions in the replay (is an episode long enough?)"
    with pytest.raises(ValueError, match=re.escape(msg)):
        sampler.sample(storage, 8, np.random.default_rng(0))


def test_bytes_per_step_is_about_one_frame():
    storage = FrameRingStorage(100, (3, 84, 84), (6,))
    bytes_per_step = storage.bytes_per_step
    print(f"bytes_per_step for frame (3, 84, 84) and action (6,): {bytes_per_step}")
    assert 21168 <= bytes_per_step <= 22000  # one 3x84x84 uint8 frame, not two 9x84x84 stacks
    assert storage.frames.shape == (100, 3, 84, 84) and storage.frames.dtype == np.uint8
    total = sum(a.nbytes for a in (storage.frames, storage.actions, storage.rewards, storage.discounts))
    assert total + storage.episode_steps.nbytes == 100 * bytes_per_step


def test_add_rejects_mismatched_shapes():
    storage = FrameRingStorage(4, (3, 5, 5), (2,))
    with pytest.raises(
        ValueError,
        match=re.escape("frame (1, 5, 5) / action (2,) do not match the storage's (3, 5, 5) / (2,)"),
    ):
        storage.add(np.zeros((1, 5, 5), np.uint8), np.zeros(2, np.float32), 0.0, 1.0, True)
    with pytest.raises(
        ValueError, match=re.escape("frame (3, 5, 5) / action () do not match the storage's (3, 5, 5) / (2,)")
    ):
        storage.add(np.zeros((3, 5, 5), np.uint8), np.float32(0.0), 0.0, 1.0, True)
    assert storage.rewards.dtype == storage.discounts.dtype == storage.actions.dtype == np.float32
    assert storage.num_added == 0


# ----------------------------------------------------------------------------- frame locations

NEEDS_CUDA = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
LOCATIONS = [
    ("device", "cpu"),
    ("pinned", "cpu"),  # page-locked with CUDA, pageable torch memory without
    pytest.param("device", "cuda", marks=NEEDS_CUDA),
]


@pytest.mark.parametrize(("frames_on", "device"), LOCATIONS)
def test_torch_frame_storage_samples_exactly_what_the_numpy_one_does(frames_on, device):
    """Same steps, same RNG: bit-identical batches wherever the frames live, across wrap-around."""
    host = FrameRingStorage(40, FRAME_SHAPE, (ACTION_DIM,))
    other = FrameRingStorage(40, FRAME_SHAPE, (ACTION_DIM,), frames_on=frames_on, device=device)
    assert isinstance(other.frames, torch.Tensor) and other.frames.dtype == torch.uint8
    pinned = frames_on == "pinned" and torch.cuda.is_available()
    assert other.frames.is_pinned() == pinned
    sampler = NStepSampler(nstep=3, discount=0.99, frame_stack=3)
    for frame, action, reward, discount, first in make_steps(LENGTHS, seed=4):
        host.add(frame, action, reward, discount, first)
        other.add(frame, action, reward, discount, first)
    assert host.num_added > host.capacity  # wrapped around
    for seed in range(3):
        a = sampler.sample(host, 32, np.random.default_rng(seed))
        b = sampler.sample(other, 32, np.random.default_rng(seed))
        assert isinstance(b.obs, torch.Tensor) and b.obs.device.type == torch.device(device).type
        assert b.obs.is_pinned() == pinned  # gathered into page-locked memory: async copies
        np.testing.assert_array_equal(b.obs.cpu().numpy(), a.obs)
        np.testing.assert_array_equal(b.next_obs.cpu().numpy(), a.next_obs)
        for key in ("action", "reward", "discount"):
            np.testing.assert_array_equal(getattr(b, key), getattr(a, key))
    assert other.bytes_per_step == host.bytes_per_step


def test_torch_frame_storage_round_trips_through_the_archive(tmp_path):
    from shiftnorm.replay.archive import ReplayArchive

    saved = FrameRingStorage(30, FRAME_SHAPE, (ACTION_DIM,), frames_on="device")
    for frame, action, reward, discount, first in make_steps(LENGTHS, seed=5):
        saved.add(frame, action, reward, discount, first)
    archive = ReplayArchive(tmp_path)
    archive.write(saved, 0)
    restored = FrameRingStorage(30, FRAME_SHAPE, (ACTION_DIM,))  # numpy, from a torch-written archive
    archive.restore(restored, saved.num_added, saved._next_episode_step)
    sampler = NStepSampler(nstep=2, discount=0.9, frame_stack=3)
    a = sampler.sample(saved, 16, np.random.default_rng(0))
    b = sampler.sample(restored, 16, np.random.default_rng(0))
    np.testing.assert_array_equal(a.obs.numpy(), b.obs)
    np.testing.assert_array_equal(a.next_obs.numpy(), b.next_obs)
    back = FrameRingStorage(30, FRAME_SHAPE, (ACTION_DIM,), frames_on="device")  # and into torch again
    archive.restore(back, saved.num_added, saved._next_episode_step)
    assert torch.equal(back.frames, saved.frames)


def test_unknown_frame_location_raises():
    with pytest.raises(ValueError, match="frames_on='gpu': allowed host, pinned, device"):
        FrameRingStorage(4, FRAME_SHAPE, (ACTION_DIM,), frames_on="gpu")
