"""What the trunks' BatchNorm sees in training and when acting, on real frames, for a trained ShiftNorm.

Usage: python scripts/measure_view_mixing.py CHECKPOINT.ckpt [--task cartpole_swingup] [--steps 500]
    [--no-shadows]

Plays ``--steps`` env steps with the checkpoint's deterministic policy (the frames acting sees), then
for the actor's and the critic's trunk (Linear -> BatchNorm1d -> tanh) prints, averaged over the
feature dimensions:
- act/running: variance of the Linear output on single mu-shifted views (acting) over BatchNorm's
  running variance (what acting is normalized by); 1 when acting sees what BatchNorm learned;
- act/train: the same variance over that of what BatchNorm sees in an update on the same frames
  (K sigma-shifted views: their average under view_mixing=features, every view under per_view_norm);
- single/mixed: variance of single views over that of the K-view average, the ratio the features
  scheme puts between training and acting;
- post-BN act/train: variance of BatchNorm's output (before tanh) when acting over in training, the
  mismatch that remains downstream of BatchNorm under either scheme.
"""

from __future__ import annotations

import argparse
import copy
import json

import numpy as np
import torch

from shiftnorm.agents.shiftnorm import ShiftNorm
from shiftnorm.envs.dmc import DMCPixels, RenderEffects


def play(agent: ShiftNorm, task: str, steps: int, shadows: bool, seed: int = 100) -> torch.Tensor:
    env = DMCPixels(task, seed=seed, render=RenderEffects(shadows=shadows))
    ts, frames = env.reset(), []
    for _ in range(steps):
        frames.append(ts.observation)
        ts = env.step(agent.act(ts.observation, 10**9, eval_mode=True))
        if ts.last:
            ts = env.reset()
    return torch.as_tensor(np.stack(frames)).float()


def ratios(agent: ShiftNorm, obs: torch.Tensor) -> dict[str, dict[str, float]]:
    agent.eval()
    with torch.no_grad():
        h_act = agent.encoder(agent.aug.mean_shift(obs))
        update_copy = copy.deepcopy(agent).train()  # an update's forward, buffers of the copy only
        torch.manual_seed(0)
        h_views, _ = update_copy.encode_views(obs)  # (K, N, repr_dim)
    out = {}
    for name, trunk in (("actor", agent.actor.trunk), ("critic", agent.critic.trunk)):
        linear, norm = trunk[0], trunk[1]
        with torch.no_grad():
            z_act = linear(h_act)
            z_views = linear(h_views.reshape(-1, h_views.shape[-1])).view(*h_views.shape[:2], -1)
            z_mixed = z_views.mean(0)
            seen = z_mixed if agent.view_mixing == "features" else z_views.reshape(-1, z_views.shape[-1])
            running = norm.running_var
            bn_act = (z_act - norm.running_mean) / torch.sqrt(running + norm.eps)
            mean, var = seen.mean(0), seen.var(0, unbiased=False)
            if agent.view_mixing == "features":
                bn_train = (z_mixed - mean) / torch.sqrt(var + norm.eps)
            else:
                bn_train = ((z_views - mean) / torch.sqrt(var + norm.eps)).mean(0)
        out[name] = {
            "act/running": float((z_act.var(0) / running).mean()),
            "act/train": float((z_act.var(0) / seen.var(0)).mean()),
            "single/mixed": float((z_views[0].var(0) / z_mixed.var(0)).mean()),
            "post-BN act/train": float((bn_act.var(0) / bn_train.var(0)).mean()),
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint")
    parser.add_argument("--task", default="cartpole_swingup")
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--no-shadows", action="store_true", help="the run was trained with shadows off")
    args = parser.parse_args()
    agent = ShiftNorm.load_from_checkpoint(args.checkpoint, map_location="cpu", weights_only=False)
    obs = play(agent, args.task, args.steps, shadows=not args.no_shadows)
    result = {"view_mixing": agent.view_mixing, "frames": len(obs), **ratios(agent, obs)}
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
