"""Does a trained critic rank actions as the env does? One-step counterfactual branches.

    python scripts/critic_ranking.py CKPT [CKPT ...] [--episodes 10] [--every 50] [--horizon 100]

CKPT is a training run's checkpoint folder or .ckpt (the learning check keeps each run's
``final.ckpt`` under <work>/checkpoints/<run name>/<run id>/); the run's task must have a 1-D
action (cartpole). The checkpoint plays the evaluation episodes of ``shiftnorm-eval`` (the eval env
of its training seed, the policy's mean action). Every ``--every`` env steps (from step
``--every // 2``) the env's state is kept (``DMCPixels.snapshot``), and at each kept state s:

- the critic's action gap G = min(Q1, Q2)(s, +1) - min(Q1, Q2)(s, -1), on the encoded frames the
  policy saw there (the min of the two heads, as the actor's loss takes it);
- the env's answer D = R(+1) - R(-1), where R(a) is the discounted return (the run's discount per
  env step, its critic's) of taking ``a`` for one env step from s and then the deterministic policy
  for ``--horizon`` env steps (``DMCPixels.restore``: both branches start from the same physics
  state and frames).

A critic that assigns credit to actions orders the two as the env does (sign(G) = sign(D)) on more
than half of the states; a critic whose updates never saw which action earned a reward (the learning
check's ``action_shuffle`` control) should rank no better than chance, 1/2. Printed per checkpoint:
the sign agreement with its one-sided binomial p against 1/2, the rank correlation of G with D, and
the median |G| and |D|
(docs/learning-check.md, "Does the critic rank actions as the env does?").
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import torch

from shiftnorm.agents.online import evaluation_mode
from shiftnorm.data.eval_episodes import run_episodes
from shiftnorm.envs.dmc import DMCPixels, EnvSnapshot
from shiftnorm.evaluate import EvalConfig, checkpoint_file
from shiftnorm.learn_check_order import load_checkpoint_policy


def branch_return(
    env: DMCPixels, agent, snap: EnvSnapshot, action: np.ndarray, horizon: int, step: int, gamma: float
) -> float:
    """R(action) from ``snap``: ``action`` for one env step, then the policy's mean for ``horizon``."""
    env.restore(snap)
    ts = env.step(action)
    total, weight = ts.reward, gamma
    for _ in range(horizon):
        if ts.last:
            break
        ts = env.step(agent.act(ts.observation, step, True))
        total += weight * ts.reward
        weight *= gamma
    return total


def action_gap(agent, obs: np.ndarray) -> float:
    """min(Q1, Q2)(s, +1) - min(Q1, Q2)(s, -1) at the observation ``obs``."""
    with evaluation_mode(agent):
        h = agent.encode_for_acting(agent._obs_tensor(obs))
        q = [torch.min(*agent.critic(h, torch.full((1, 1), a, device=h.device))).item() for a in (1.0, -1.0)]
    return q[0] - q[1]


def one_sided_binomial_p(k: int, n: int) -> float:
    """P(X >= k) for X ~ Binomial(n, 1/2)."""
    return sum(math.comb(n, i) for i in range(k, n + 1)) / 2.0**n


def rank_correlation(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman's rho (ranks by argsort; the values here are continuous, so ties do not occur)."""
    rx, ry = np.argsort(np.argsort(x)), np.argsort(np.argsort(y))
    return float(np.corrcoef(rx, ry)[0, 1])


def measure(path: Path, episodes: int, every: int, horizon: int) -> dict[str, float]:
    run = load_checkpoint_policy(path)
    env, agent = run.fresh_env(), run.agent
    if env.action_shape != (1,):
        raise SystemExit(f"{path}: action shape {env.action_shape}; this measurement needs a 1-D action")
    gamma = float(run.cfg.agent.replay.discount)  # the run's discount per env step, its critic's
    kept: list[tuple[EnvSnapshot, np.ndarray]] = []
    t = 0  # env steps into the current episode

    def new_episode(_: int) -> None:
        nonlocal t
        t = 0

    def keeping(obs: np.ndarray, env_step: int, eval_mode: bool) -> np.ndarray:
        nonlocal t
        if t % every == every // 2:
            kept.append((env.snapshot(), obs))
        t += 1
        return agent.act(obs, env_step, eval_mode)

    with torch.no_grad():
        done = run_episodes(env, keeping, episodes, run.env_step, before_episode=new_episode)
        # the branches run after the episodes, so they change none of them
        plus, minus = np.ones(1, np.float32), -np.ones(1, np.float32)
        gaps = [action_gap(agent, obs) for _, obs in kept]
        diffs = [
            branch_return(env, agent, snap, plus, horizon, run.env_step, gamma)
            - branch_return(env, agent, snap, minus, horizon, run.env_step, gamma)
            for snap, _ in kept
        ]
    g, d = np.array(gaps), np.array(diffs)
    counted = (g != 0) & (d != 0)
    agree = int(np.sum(np.sign(g[counted]) == np.sign(d[counted])))
    return {
        "eval_return": float(np.mean(done.returns)),
        "states": int(counted.sum()),
        "agreement": agree / max(int(counted.sum()), 1),
        "p": one_sided_binomial_p(agree, int(counted.sum())),
        "rho": rank_correlation(g, d),
        "gap": float(np.median(np.abs(g))),
        "diff": float(np.median(np.abs(d))),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", type=Path)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--every", type=int, default=50, help="env steps between kept states")
    parser.add_argument("--horizon", type=int, default=100, help="env steps of the policy after the branch")
    args = parser.parse_args()
    for given in args.checkpoints:
        start = time.time()
        path = checkpoint_file(EvalConfig(checkpoint=str(given)), "", given)
        m = measure(path, args.episodes, args.every, args.horizon)
        print(
            f"{given}: eval return {m['eval_return']:.1f}; {m['states']} states; sign agreement "
            f"{m['agreement']:.2f} (one-sided p {m['p']:.2g}); rank correlation {m['rho']:+.2f}; median |G| "
            f"{m['gap']:.3g}, |D| {m['diff']:.3g}; {time.time() - start:.0f} s",
            flush=True,
        )


if __name__ == "__main__":
    main()
