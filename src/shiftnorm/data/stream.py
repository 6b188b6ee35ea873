"""The IterableDataset that interleaves the two halves of online RL.

Each iteration collects ``update_every_steps`` env steps with the current policy, writes them to the
replay, then (once ``num_seed_frames`` have been collected) yields one sampled Batch. Evaluation runs
on its own env every ``eval_every_frames``. Finished episodes and evaluations travel to the agent
inside the next batch, so the stream knows nothing of Lightning and the agent never reaches back.

A batch whose block ended exactly at an episode's end is marked ``at_episode_boundary``: the next
reset is deferred to the next block, so the stream's whole state is then a few counters, RNG states
and the replay, which ``state_dict``/``load_state_dict`` save and restore for an exact resume.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
from torch.utils.data import IterableDataset

from shiftnorm.data.batch import Batch, EpisodeRecord, EvalRecord
from shiftnorm.data.eval_episodes import Policy, run_episodes
from shiftnorm.data.eval_worker import EvalWorker
from shiftnorm.envs.dmc import DMCPixels, TimeStep
from shiftnorm.replay.archive import ReplayArchive
from shiftnorm.replay.sampler import NStepSampler
from shiftnorm.replay.storage import FrameRingStorage
from shiftnorm.runtime.videos import EvalVideos

log = logging.getLogger("shiftnorm")

MAX_STOP_WAIT_FRAMES = 1000  # one DMC episode: a stop waits at most this long for an episode end


class OnlineStream(IterableDataset):
    def __init__(
        self,
        train_env: DMCPixels,
        eval_env: DMCPixels,
        storage: FrameRingStorage,
        sampler: NStepSampler,
        policy: Policy,
        *,
        batch_size: int,
        num_train_frames: int,
        num_seed_frames: int,
        update_every_steps: int,
        eval_every_frames: int,
        num_eval_episodes: int,
        seed: int,
        archive: ReplayArchive | None = None,
        stop: threading.Event | None = None,
        videos: EvalVideos | None = None,
        eval_worker: EvalWorker | None = None,
    ) -> None:
        super().__init__()
        self.train_env, self.eval_env = train_env, eval_env
        self.storage, self.sampler, self.policy = storage, sampler, policy
        self.batch_size = batch_size
        self.num_train_frames = num_train_frames
        self.num_seed_frames = num_seed_frames
        self.update_every_steps = update_every_steps
        self.eval_every_frames = eval_every_frames
        self.num_eval_episodes = num_eval_episodes
        self.action_repeat = train_env.action_repeat
        self.archive = archive
        self.stop = stop if stop is not None else threading.Event()
        self.videos = videos
        self.eval_worker = eval_worker  # None: evaluations run in the loop (sequentially)
        # the frame count after the last env step of the budget (it is reached in whole env steps)
        self.last_frame = -(-num_train_frames // self.action_repeat) * self.action_repeat
        self.rng = np.random.default_rng(seed)
        self.env_steps = 0
        self.next_eval_frame = 0
        self._ts: TimeStep | None = None  # None: the next step starts a new episode
        self._episode_reward, self._episode_steps = 0.0, 0
        self._started = False
        self._persisted_until = 0  # replay positions below this are in the archive
        self._pending_episodes: list[EpisodeRecord] = []
        self._pending_evals: list[EvalRecord] = []
        # For display only (the progress bar; not part of the state): progress(phase, frames) after
        # every env step ("seed" or "train") and before every evaluation episode ("eval 2/10").
        self.progress: Callable[[str, int], None] | None = None
        self.last_train_return: float | None = None
        self.last_eval_return: float | None = None

    @property
    def frames(self) -> int:
        return self.env_steps * self.action_repeat

    def _store(self, ts: TimeStep) -> None:
        self.storage.add(ts.frame, ts.action, ts.reward, ts.discount, ts.first)

    def _begin_episode(self) -> None:
        self._ts = self.train_env.reset()
        self._store(self._ts)
        self._episode_reward, self._episode_steps = 0.0, 0

    def _maybe_evaluate(self) -> None:
        if self.eval_every_frames > 0 and self.frames >= self.next_eval_frame:
            index = self.next_eval_frame // self.eval_every_frames  # 0, 1, 2, ... (a resume keeps it)
            while self.next_eval_frame <= self.frames:
                self.next_eval_frame += self.eval_every_frames
            is_final = self.next_eval_frame > self.last_frame
            record = self.videos is not None and self.videos.schedule.records(index, is_final)
            if self.eval_worker is None:
                self._pending_evals.append(self.evaluate(record_video=record))
                return
            frames, env_steps = self.frames, self.env_steps
            finished = self.eval_worker.start(
                lambda policy: self.evaluate(record, policy=policy, frames=frames, env_steps=env_steps)
            )
            self._collect_eval(finished)

    def _collect_eval(self, record: EvalRecord | None) -> None:
        if record is not None:
            self._pending_evals.append(record)

    def _finish_evals(self) -> None:
        """Wait for a concurrent evaluation in flight, so its record goes with the next batch."""
        if self.eval_worker is not None:
            self._collect_eval(self.eval_worker.wait())

    def evaluate(
        self,
        record_video: bool = False,
        policy: Policy | None = None,
        frames: int | None = None,
        env_steps: int | None = None,
    ) -> EvalRecord:
        """Run ``num_eval_episodes`` with the deterministic policy on the eval env; with
        ``record_video``, hand the first episode's frames to ``videos.write``. ``policy``, ``frames``
        and ``env_steps`` default to the stream's own now (a concurrent evaluation passes its snapshot's)."""
        policy = self.policy if policy is None else policy
        frames = self.frames if frames is None else frames
        env_steps = self.env_steps if env_steps is None else env_steps
        env_random_state = self.eval_env.random_state()

        def before_episode(episode: int) -> None:
            if self.progress is not None and self.eval_worker is None:  # the bar shows training's phase
                self.progress(f"eval {episode + 1}/{self.num_eval_episodes}", frames)

        done = run_episodes(
            self.eval_env,
            policy,
            self.num_eval_episodes,
            env_steps,
            record=self._video_frame if record_video else None,
            before_episode=before_episode,
        )
        if done.video is not None:
            self.videos.write(frames, done.video, self.eval_env.steps_per_second)
        n = self.num_eval_episodes
        mean_return = sum(done.returns) / n
        self.last_eval_return = mean_return
        length_frames = sum(done.steps) * self.action_repeat / n
        return EvalRecord(frames, mean_return, length_frames, n, env_random_state)

    def _video_frame(self, ts: TimeStep) -> np.ndarray:
        if self.videos.render_size is None:
            return ts.frame.transpose(1, 2, 0)  # the newest frame of the observation, (H, W, 3)
        return self.eval_env.render_view(self.videos.render_size)

    def _env_step(self) -> None:
        if self._ts is None:
            self._begin_episode()
        action = self.policy(self._ts.observation, self.env_steps, False)
        ts = self.train_env.step(action)
        self._store(ts)
        self.env_steps += 1
        self._episode_reward += ts.reward
        self._episode_steps += 1
        if ts.last:
            self._pending_episodes.append(
                EpisodeRecord(self.frames, self._episode_reward, self._episode_steps * self.action_repeat)
            )
            self._ts = None  # reset lazily, at the next step
            self.last_train_return = self._episode_reward
        else:
            self._ts = ts
        if self.progress is not None:
            self.progress("seed" if self.frames <= self.num_seed_frames else "train", self.frames)

    def __iter__(self) -> Iterator[Batch]:
        if not self._started:  # a fresh run; a restored one continues where it was saved
            self._started = True
            self._begin_episode()
            self._maybe_evaluate()
        last_time, last_frames = time.perf_counter(), self.frames
        stop_seen_frames: int | None = None
        while self.frames < self.num_train_frames:
            block_start_frames = self.frames
            for _ in range(self.update_every_steps):
                self._env_step()
                self._maybe_evaluate()
                if self.frames >= self.num_train_frames:
                    self._finish_evals()  # the last batch carries the last evaluation
                    break
            if self.eval_worker is not None:
                self._collect_eval(self.eval_worker.poll())
            if self.stop.is_set():
                self._finish_evals()  # a checkpoint needs the eval env at rest
                if stop_seen_frames is None:
                    stop_seen_frames = self.frames
                    seeding = block_start_frames < self.num_seed_frames
                    log.info("stop seen at frame %d: %s", self.frames,
                             "stopping now, before any update (nothing to checkpoint)" if seeding
                             else "going on to the episode end")  # fmt: skip
                # before updates start there is nothing worth a checkpoint; and never wait past an episode
                waited = self.frames - stop_seen_frames
                if block_start_frames < self.num_seed_frames or waited > MAX_STOP_WAIT_FRAMES:
                    return
            # DrQ-v2 updates once every update_every_steps steps, from the step num_seed_frames on.
            if block_start_frames < self.num_seed_frames:
                continue
            now = time.perf_counter()
            fps = (self.frames - last_frames) / max(now - last_time, 1e-9)
            last_time, last_frames = now, self.frames
            batch = Batch.from_arrays(
                self.sampler.sample(self.storage, self.batch_size, self.rng),
                frames=self.frames,
                env_steps=self.env_steps,
                episodes=self._pending_episodes,
                evals=self._pending_evals,
                collect_fps=fps,
                at_episode_boundary=self._ts is None,
            )
            self._pending_episodes, self._pending_evals = [], []
            yield batch

    def close(self) -> None:
        """End a concurrent evaluation's thread, freeing the eval env's rendering context on it (EGL
        contexts stay current on the thread that rendered; freed at exit from another, they fail)."""
        if self.eval_worker is not None:
            self.eval_worker.close(self.eval_env.physics.free)

    # --- exact resume ---------------------------------------------------------------------------
    def persist_replay(self) -> None:
        """Write the replay positions added since the last call to the archive."""
        if self.archive is not None:
            self.archive.write(self.storage, self._persisted_until)
            self._persisted_until = self.storage.num_added

    def state_dict(self) -> dict[str, Any]:
        """Everything a resume needs; only complete at an episode boundary (``resumable``)."""
        in_flight = self.eval_worker is not None and self.eval_worker.busy
        if self._ts is not None or self._pending_episodes or self._pending_evals or in_flight:
            return {"resumable": False, "env_steps": self.env_steps}
        return {
            "resumable": True,
            "env_steps": self.env_steps,
            "next_eval_frame": self.next_eval_frame,
            "rng": self.rng.bit_generator.state,
            "train_env_random": self.train_env.random_state(),
            "eval_env_random": self.eval_env.random_state(),
            "replay_num_added": self.storage.num_added,
            "replay_next_episode_step": self.storage._next_episode_step,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if not state.get("resumable"):
            raise ValueError("this checkpoint was not taken at an episode boundary: it cannot resume a run")
        if self.archive is None:
            raise ValueError("restoring a stream needs the replay archive it was saved with")
        self.archive.restore(self.storage, state["replay_num_added"], state["replay_next_episode_step"])
        self.archive.drop_after(state["replay_num_added"])
        self._persisted_until = state["replay_num_added"]
        self.env_steps = state["env_steps"]
        self.next_eval_frame = state["next_eval_frame"]
        self.rng.bit_generator.state = state["rng"]
        self.train_env.set_random_state(state["train_env_random"])
        self.eval_env.set_random_state(state["eval_env_random"])
        self._ts = None
        self._started = True
