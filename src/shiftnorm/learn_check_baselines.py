"""State-blind baselines of the learning check: what a policy that never looks at the pixels scores.

A threshold at or below these proves nothing about learning from pixels (docs/learning-check.md).
Physics only: with a constant action the pixels do not matter. Every candidate action is scored on
the same episodes, the evaluation env's first ``episodes`` (seed + EVAL_SEED_OFFSET, as in
training), so candidates differ by their action alone, not by which start states they drew.
"""

from __future__ import annotations

import numpy as np


def eval_env(task: str, seed: int):
    """The dm_control env of the evaluation episodes of ``seed`` (physics only: nothing renders)."""
    from shiftnorm.envs import check_tasks
    from shiftnorm.envs.dmc import split_task_name
    from shiftnorm.train import EVAL_SEED_OFFSET

    domain, task_name = split_task_name(task)
    return check_tasks.load(domain, task_name, task_kwargs={"random": seed + EVAL_SEED_OFFSET})


def _held_return(env, seed: int, episodes: int, action: np.ndarray) -> float:
    """Hold ``action`` (in [-1, 1] per component) for the eval env's first ``episodes`` episodes.

    The task's generator is reseeded first, so every call replays the episodes a freshly loaded
    ``eval_env(task, seed)`` would start with, and one loaded env serves a whole search.
    """
    from shiftnorm.envs.dmc import to_actuator_range
    from shiftnorm.train import EVAL_SEED_OFFSET

    env.task.random.seed(seed + EVAL_SEED_OFFSET)
    spec = env.action_spec()
    held = to_actuator_range(np.broadcast_to(action, spec.shape), spec.minimum, spec.maximum)
    total = 0.0
    for _ in range(episodes):
        ts = env.reset()
        while not ts.last():
            ts = env.step(held)
            total += ts.reward
    return total / episodes


def constant_action_return(task: str, seed: int, episodes: int, action: np.ndarray) -> float:
    """The mean return of holding ``action`` (in [-1, 1] per component) on the eval env's first episodes."""
    return _held_return(eval_env(task, seed), seed, episodes, action)


def saturated_push_return(task: str, seed: int, episodes: int) -> float:
    """The better of every component held at -1 or at +1 (on cartpole_swingup the cart pushed into a
    wall, ~75: where runs sit early on, docs/learning-check.md)."""
    return best_constant_action_return(task, seed, episodes, levels=2, sweeps=0)


def best_constant_action_return(
    task: str, seed: int, episodes: int, levels: int = 41, sweeps: int = 2, sweep_levels: int = 9
) -> float:
    """The best mean return of a constant action found on a grid of [-1, 1].

    First every action a*1 for ``levels`` values of a (on cartpole_swingup a constant push swings the
    pole part-way: ~175 at a = +-0.4). With several action components, then ``sweeps`` rounds of
    coordinate ascent: each component in turn tries ``sweep_levels`` values with the others held,
    keeping any gain (on walker_stand the best a*1 is not the best constant action). A search, not
    a proof: a better constant may exist.
    """
    env = eval_env(task, seed)
    dims = int(np.prod(env.action_spec().shape))
    grid = np.linspace(-1.0, 1.0, levels)
    scores = [_held_return(env, seed, episodes, np.full(dims, a)) for a in grid]
    best_score = max(scores)
    if dims == 1:
        return best_score
    best = np.full(dims, grid[int(np.argmax(scores))])
    for _ in range(sweeps):
        for i in range(dims):
            for value in np.linspace(-1.0, 1.0, sweep_levels):
                if value == best[i]:
                    continue
                candidate = best.copy()
                candidate[i] = value
                score = _held_return(env, seed, episodes, candidate)
                if score > best_score:
                    best, best_score = candidate, score
    return best_score
