"""Does a trained policy's return come from its pixels? Its evaluation, closed loop and replayed open loop.

    python scripts/open_loop_replay.py CKPT [CKPT ...] [--episodes 10]

CKPT is a training run's checkpoint folder or .ckpt (the learning check keeps each run's
``final.ckpt`` under <work>/checkpoints/<run name>/<run id>/). For each checkpoint this runs the
evaluation episodes of ``shiftnorm-eval`` (the eval env of the training seed, the policy's mean
action, ``shiftnorm.data.eval_episodes.run_episodes``) and records every action. Then a fresh env
with the same seed, whose episodes start where the evaluation's did, plays recorded action sequences
back without looking at the pixels:

- each episode its own actions (a check: the physics is deterministic, so this must give the
  closed-loop returns back to rounding);
- each episode the actions of the next episode (episode i gets episode i+1's, the last the first's):
  the policy's own actions, in its own order, but blind to the state this episode is in;
- each episode its own actions in a random order (the learning check's order test,
  ``shiftnorm.learn_check_order``): the same actions as often, at times the pixels did not choose.

A policy that ignores its pixels (a constant action, such as the saturated push or the best constant
action of ``shiftnorm.learn_check_baselines``) scores the same in all three. The policy sees nothing
but its frames, so an action sequence that changes over an episode changes because the pixels did;
the drop from the closed-loop return to the shuffled order is what that timing is worth. The next
episode's actions tell how alike the episodes' starts are: on cartpole_swingup the pole starts
hanging within ~0.01 rad of straight down, so one episode's sequence replays nearly as well on another
(docs/learning-check.md, "Do the passing policies act on their pixels?").
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import torch

from shiftnorm.evaluate import EvalConfig, checkpoint_file
from shiftnorm.learn_check_order import checkpoint_episodes, replay, shuffled_order


def measure(path: Path, episodes: int) -> dict:
    closed, sequences, fresh_env = checkpoint_episodes(
        checkpoint_file(EvalConfig(checkpoint=str(path)), "", path), episodes
    )
    own = replay(fresh_env(), sequences)
    others = replay(fresh_env(), sequences[1:] + sequences[:1])
    shuffled = replay(fresh_env(), shuffled_order(sequences))
    return {
        "closed_loop": float(np.mean(closed)),
        "own_replayed": float(np.mean(own)),
        "max_replay_error": float(np.max(np.abs(np.array(own) - np.array(closed)))),
        "other_episode": float(np.mean(others)),
        "other_episode_returns": others,
        "shuffled": float(np.mean(shuffled)),
        "closed_loop_returns": closed,
        "mean_abs_action": float(np.mean([np.mean(np.abs(s)) for s in sequences])),
        "mean_action": float(np.mean([np.mean(s) for s in sequences])),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", type=Path)
    parser.add_argument("--episodes", type=int, default=10)
    args = parser.parse_args()
    torch.set_num_threads(int(os.environ.get("TORCH_THREADS", "1")))
    print(
        "| checkpoint | closed loop | own actions replayed (max error) "
        "| next episode's actions | own actions shuffled | mean action | mean abs action |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|")
    for path in args.checkpoints:
        m = measure(path, args.episodes)
        print(
            f"| {path} | {m['closed_loop']:.1f} "
            f"| {m['own_replayed']:.1f} ({m['max_replay_error']:.1e}) | {m['other_episode']:.1f} "
            f"| {m['shuffled']:.1f} | {m['mean_action']:+.2f} | {m['mean_abs_action']:.2f} |",
            flush=True,
        )
        print(
            "  closed loop per episode: " + ", ".join(f"{r:.1f}" for r in m["closed_loop_returns"]),
            "\n  next episode's actions:  " + ", ".join(f"{r:.1f}" for r in m["other_episode_returns"]),
            flush=True,
        )


if __name__ == "__main__":
    main()
