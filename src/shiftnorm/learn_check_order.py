"""The learning check's order test: does a run's return come from acting on its pixels?

A threshold below what the best constant action scores (~174 on cartpole_swingup, above every
budget's healthy runs on 2 CPU cores) could in principle pass a policy that ignores its pixels. The
policy sees nothing but its frames and acts on its mean (``shiftnorm.data.eval_episodes``), so its
actions change over an episode only because the pixels do. The test plays the run's evaluation
episodes twice: closed loop, recording each action, then, on a fresh env whose episodes start where
those did, each episode's own actions again in a random order: the same actions as often, at times
the pixels did not choose. A policy that ignores its pixels (any constant action) scores the same
both ways; the gain of the closed loop over the shuffled order is what the pixels' timing earns
(docs/learning-check.md, "Do the passing policies act on their pixels?").
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from shiftnorm.data.eval_episodes import Policy, run_episodes
from shiftnorm.envs.dmc import DMCPixels
from shiftnorm.learn_check_judge import RunResult

SHUFFLE_SEED = 0  # the generator of the shuffled order (fixed: a rerun gives the same test)


@dataclass(frozen=True)
class OrderTest:
    closed_loop: float  # the mean return of the episodes, acting on the pixels
    shuffled: float  # the same starts, each episode's own actions in a random order

    @property
    def gain(self) -> float:
        return self.closed_loop - self.shuffled


def replay(env: DMCPixels, sequences: list[list[np.ndarray]]) -> list[float]:
    """Episode i of ``env`` (from its current RandomState) played with the actions ``sequences[i]``."""
    returns = []
    for actions in sequences:
        ts = env.reset()
        total, step = 0.0, 0
        while not ts.last:
            ts = env.step(actions[step])
            total += ts.reward
            step += 1
        if step != len(actions):
            raise RuntimeError(f"an episode took {step} steps, its action sequence {len(actions)}")
        returns.append(total)
    return returns


def recorded_episodes(
    env: DMCPixels, policy: Policy, episodes: int, env_step: int
) -> tuple[list[float], list[list[np.ndarray]]]:
    """``episodes`` evaluation episodes of ``policy`` on ``env``: their returns and their actions."""
    sequences: list[list[np.ndarray]] = []

    def recording(obs: np.ndarray, step: int, eval_mode: bool) -> np.ndarray:
        action = np.array(policy(obs, step, eval_mode), copy=True)
        sequences[-1].append(action)
        return action

    done = run_episodes(env, recording, episodes, env_step, before_episode=lambda _: sequences.append([]))
    return done.returns, sequences


def shuffled_order(sequences: list[list[np.ndarray]]) -> list[list[np.ndarray]]:
    """Each sequence's own actions, permuted."""
    rng = np.random.default_rng(SHUFFLE_SEED)
    return [[actions[i] for i in rng.permutation(len(actions))] for actions in sequences]


def order_test(make_env: Callable[[], DMCPixels], policy: Policy, episodes: int, env_step: int) -> OrderTest:
    """The test on the episodes of ``make_env()`` (each call a fresh env, the same episodes)."""
    closed, sequences = recorded_episodes(make_env(), policy, episodes, env_step)
    shuffled = replay(make_env(), shuffled_order(sequences))
    return OrderTest(float(np.mean(closed)), float(np.mean(shuffled)))


@dataclass(frozen=True)
class CheckpointPolicy:
    """A training run's checkpoint as ``shiftnorm-eval checkpoint=<path>`` loads it."""

    agent: Any  # the trained agent, its weights loaded, in eval mode
    cfg: Any  # the run's composed config
    fresh_env: Callable[[], DMCPixels]  # each call a fresh eval env of the training seed: the same episodes
    env_step: int  # the training env step the checkpoint reached (what the policy is told)


def load_checkpoint_policy(path: Path) -> CheckpointPolicy:
    from shiftnorm.evaluate import EvalConfig, build_agent, load
    from shiftnorm.train import EVAL_SEED_OFFSET, make_env

    loaded = load(path, EvalConfig(checkpoint=str(path)))
    cfg = loaded.cfg

    def fresh_env() -> DMCPixels:
        return make_env(cfg, cfg.seed + EVAL_SEED_OFFSET)

    agent = build_agent(loaded, fresh_env(), make_env(cfg, cfg.seed))
    return CheckpointPolicy(agent, cfg, fresh_env, loaded.frames // cfg.task.action_repeat)


def checkpoint_episodes(
    path: Path, episodes: int
) -> tuple[list[float], list[list[np.ndarray]], Callable[[], DMCPixels]]:
    """A training run's checkpoint on the eval env of its training seed, acting as
    ``shiftnorm-eval checkpoint=<path>`` acts: the returns and actions of ``episodes`` episodes, and a
    factory of fresh envs whose episodes start where those did."""
    import torch

    run = load_checkpoint_policy(path)
    with torch.no_grad():
        returns, sequences = recorded_episodes(run.fresh_env(), run.agent.act, episodes, run.env_step)
    return returns, sequences, run.fresh_env


def checkpoint_order_test(path: Path, episodes: int) -> OrderTest:
    """The order test of a training run's checkpoint (``checkpoint_episodes``)."""
    closed, sequences, fresh_env = checkpoint_episodes(path, episodes)
    shuffled = replay(fresh_env(), shuffled_order(sequences))
    return OrderTest(float(np.mean(closed)), float(np.mean(shuffled)))


def final_checkpoint(works: list[Path], run_id: str) -> Path | None:
    """The ``final.ckpt`` of training run ``run_id`` under one of the check's work folders (each run
    keeps it in <work>/checkpoints/<run name>/<run id>/)."""
    if not run_id:
        return None
    for work in works:
        for path in sorted((work / "checkpoints").glob(f"*/{run_id}/final.ckpt")):
            return path
    return None


def with_order_test(check: dict[str, Any], r: RunResult, works: list[Path], episodes: int) -> RunResult:
    """``r`` with the order test of its final weights when the check has one and the run reached its
    threshold (below it the run fails anyway; ~1 min a run: ``episodes`` episodes, played twice)."""
    agent = r.control_of or r.agent
    if check.get("min_gain_over_shuffled_order") is None or agent not in check["thresholds"]:
        return r
    score = r.score(int(check.get("score_last_evals", 1)))
    path = final_checkpoint(works, r.run_id)
    if r.status != "FINISHED" or score is None or score < float(check["thresholds"][agent]) or path is None:
        return r
    test = checkpoint_order_test(path, episodes)
    print(
        f"[learn-check] {r.agent} seed {r.seed}: order test: closed loop {test.closed_loop:.1f}, own actions "
        f"shuffled {test.shuffled:.1f}, gain {test.gain:+.1f} ({path})",
        flush=True,
    )
    return replace(r, closed_loop_return=test.closed_loop, shuffled_return=test.shuffled)
