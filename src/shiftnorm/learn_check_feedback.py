"""Random feedback policies: what a policy that acts on the state, but learned nothing, scores.

The learning check's state-blind baselines (``learn_check_baselines``) bound what ignoring the
pixels earns; the order test (``learn_check_order``) shows that a passing policy acts on them. Neither
says whether acting on the state *well* takes learning: a policy can time its actions on the state
by chance. This module measures that chance on a task. Each policy is drawn at random and never
trained: a linear bang-bang feedback law on the physics observation,

    a = sign(W o_std + b),   W ~ N(0, I), b ~ N(0, I),   o_std = o / (per-feature std of o)

(every action component +-1, as the learned policies measured on cartpole_swingup are). Each is
scored as the check scores a run: the mean return of the evaluation env's first episodes, each
action held for ``action_repeat`` physics steps, closed loop and with each episode's own actions
replayed in a random order (the order test's gain). The fraction of random policies that reach a
threshold and the order test's margin is the rate at which a build that learned nothing, but acts
on its pixels, would pass them (docs/learning-check.md, "action_shuffle on seeds 2, 4 and 5").

Physics only (nothing renders): the physics observation is more than a policy sees in 48 px frames,
so this is a reference class, not a model of any broken build.

    python -m shiftnorm.learn_check_feedback [--config conf/learn_check.yaml] --seeds 2 4 5 --policies 100
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shiftnorm.learn_check_baselines import eval_env
from shiftnorm.learn_check_order import shuffled_order

STD_FLOOR = 1e-3  # a feature that never moves in the scaling episode gets this std, not 0


@dataclass(frozen=True)
class FeedbackPolicy:
    """a = sign(weights @ (o / scale) + bias), 0 mapped to +1; weights (A, D), bias (A,), scale (D,)."""

    weights: np.ndarray
    bias: np.ndarray
    scale: np.ndarray

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        pre = self.weights @ (observation / self.scale) + self.bias
        return np.where(pre >= 0.0, 1.0, -1.0)


def flat_observation(time_step) -> np.ndarray:
    """The physics observation as one float64 vector (dm_control's dict, keys in their order)."""
    return np.concatenate([np.asarray(v, dtype=np.float64).ravel() for v in time_step.observation.values()])


def _play(
    env, seed: int, episodes: int, action_repeat: int, act
) -> tuple[list[float], list[list[np.ndarray]]]:
    """The eval env's first ``episodes`` episodes (its generator reseeded as ``eval_env`` seeds it),
    each action ``act(observation, episode, step)`` held for ``action_repeat`` physics steps."""
    from shiftnorm.envs.dmc import to_actuator_range
    from shiftnorm.train import EVAL_SEED_OFFSET

    env.task.random.seed(seed + EVAL_SEED_OFFSET)
    spec = env.action_spec()
    returns, sequences = [], []
    for episode in range(episodes):
        ts, total, actions = env.reset(), 0.0, []
        while not ts.last():
            action = np.asarray(act(flat_observation(ts), episode, len(actions)), dtype=np.float64)
            actions.append(action)
            held = to_actuator_range(action.reshape(spec.shape), spec.minimum, spec.maximum)
            for _ in range(action_repeat):
                ts = env.step(held)
                total += ts.reward
                if ts.last():
                    break
        returns.append(total)
        sequences.append(actions)
    return returns, sequences


def observation_scale(env, seed: int, action_repeat: int) -> np.ndarray:
    """Per-feature std of the physics observation over one uniform-random episode (floored)."""
    rng = np.random.default_rng(seed)
    dims = int(np.prod(env.action_spec().shape))
    seen: list[np.ndarray] = []

    def act(observation: np.ndarray, episode: int, step: int) -> np.ndarray:
        seen.append(observation)
        return rng.uniform(-1.0, 1.0, size=dims)

    _play(env, seed, 1, action_repeat, act)
    return np.maximum(np.std(np.array(seen), axis=0), STD_FLOOR)


def closed_and_shuffled(
    env, seed: int, episodes: int, action_repeat: int, policy: FeedbackPolicy
) -> tuple[float, float]:
    """The policy's mean return closed loop, and with each episode's own actions in a random order."""
    closed, sequences = _play(env, seed, episodes, action_repeat, lambda o, e, s: policy(o))
    order = shuffled_order(sequences)
    shuffled, _ = _play(env, seed, episodes, action_repeat, lambda o, e, s: order[e][s])
    return float(np.mean(closed)), float(np.mean(shuffled))


def random_feedback_returns(
    task: str, seed: int, episodes: int, action_repeat: int, policies: int, draw_seed: int = 0
) -> np.ndarray:
    """(policies, 2): each random policy's closed-loop and shuffled-order mean return on the eval env
    of ``seed`` (the policies are drawn from ``draw_seed``, the same on every seed)."""
    env = eval_env(task, seed)
    scale = observation_scale(env, seed, action_repeat)
    dims = int(np.prod(env.action_spec().shape))
    rng = np.random.default_rng(draw_seed)
    rows = []
    for _ in range(policies):
        policy = FeedbackPolicy(rng.normal(size=(dims, scale.size)), rng.normal(size=dims), scale)
        rows.append(closed_and_shuffled(env, seed, episodes, action_repeat, policy))
    return np.array(rows)


def summary(returns: np.ndarray, thresholds: list[float], min_gain: float) -> list[str]:
    """Quantiles of the closed-loop returns and, per threshold, the fraction reaching it with and
    without the order test's gain."""
    closed, gain = returns[:, 0], returns[:, 0] - returns[:, 1]
    q10, q50, q90 = np.percentile(closed, [10, 50, 90])
    lines = [f"closed loop: 10% {q10:.1f}, median {q50:.1f}, 90% {q90:.1f}, max {closed.max():.1f}"]
    for t in thresholds:
        reach = closed >= t
        lines.append(
            f">= {t:g}: {reach.mean():.1%} of {len(closed)}; and gain >= {min_gain:g}: "
            f"{(reach & (gain >= min_gain)).mean():.1%}"
        )
    return lines


def main(argv: list[str] | None = None) -> None:
    from shiftnorm.config.compose import CONF_DIR, compose_config
    from shiftnorm.learn_check import load_check_config

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--config", type=Path, default=CONF_DIR / "learn_check.yaml", help="the check's config"
    )
    parser.add_argument("--seeds", type=int, nargs="+", default=None, help="default: the check's seeds")
    parser.add_argument("--policies", type=int, default=100)
    parser.add_argument("--thresholds", type=float, nargs="+", default=None, help="default: the check's")
    args = parser.parse_args(argv)
    if args.policies < 1:
        print(f"error: --policies={args.policies} (allowed: an integer >= 1)", file=sys.stderr)
        sys.exit(2)
    try:
        check = load_check_config(args.config)
    except (OSError, ValueError) as exc:
        print(f"error: --config={args.config}: {exc}", file=sys.stderr)
        sys.exit(2)
    cfg = compose_config([f"preset={check['preset']}", f"task={check['task']}"])
    thresholds = args.thresholds or sorted(set(check["thresholds"].values()))
    min_gain = float(check.get("min_gain_over_shuffled_order") or 0.0)
    for seed in args.seeds or check["seeds"]:
        returns = random_feedback_returns(
            check["task"], seed, int(cfg.num_eval_episodes), int(cfg.task.action_repeat), args.policies
        )
        for line in summary(returns, thresholds, min_gain):
            print(f"{check['task']} seed {seed}: {line}", flush=True)


if __name__ == "__main__":
    main()
