"""What state-blind policies score on candidate tasks for the learning check (docs/learning-check.md).

Usage: python scripts/learn_check_screen.py TASK [TASK ...] [--seed 1] [--episodes 10] [--action-repeat 2]

Physics only, on the evaluation env's episodes of ``--seed`` (seed + EVAL_SEED_OFFSET, as a run's
evaluations): the uniform random policy (a new action every ``--action-repeat`` frames, as
``agent=random``), the saturated push (every component at -1 or +1), the best a*1 on a 21-level
grid and that followed by coordinate ascent (``shiftnorm.learn_check_baselines``). A task gives the
check wide margins only if a learner within budget clears the best of these by far; that part needs
training runs (docs/learning-check.md, "Candidate tasks").
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from shiftnorm.learn_check_baselines import best_constant_action_return, eval_env, saturated_push_return


def random_policy_return(task: str, seed: int, episodes: int, action_repeat: int) -> tuple[float, float]:
    """Mean and standard deviation of the uniform random policy's episode returns."""
    env = eval_env(task, seed)
    spec = env.action_spec()
    rng = np.random.default_rng(seed)
    returns = []
    for _ in range(episodes):
        ts, total, frame = env.reset(), 0.0, 0
        while not ts.last():
            if frame % action_repeat == 0:
                action = rng.uniform(spec.minimum, spec.maximum)
            ts = env.step(action)
            total += ts.reward
            frame += 1
        returns.append(total)
    return float(np.mean(returns)), float(np.std(returns))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("tasks", nargs="+")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--action-repeat", type=int, default=2)
    args = parser.parse_args()
    print("| task | random (mean +- sd) | saturated push | best a*1 | + coordinate ascent | seconds |")
    print("|---|---:|---:|---:|---:|---:|")
    for task in args.tasks:
        start = time.monotonic()
        mean, sd = random_policy_return(task, args.seed, args.episodes, args.action_repeat)
        saturated = saturated_push_return(task, args.seed, args.episodes)
        diagonal = best_constant_action_return(task, args.seed, args.episodes, levels=21, sweeps=0)
        searched = best_constant_action_return(task, args.seed, args.episodes, levels=21)
        print(
            f"| {task} | {mean:.1f} +- {sd:.1f} | {saturated:.1f} | {diagonal:.1f} | {searched:.1f} "
            f"| {time.monotonic() - start:.0f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
