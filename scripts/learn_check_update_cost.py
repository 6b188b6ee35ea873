"""Seconds per update of the learning check's learners at candidate image sizes and batch sizes.

    python scripts/learn_check_update_cost.py --agents drqv2,shiftnorm --sizes 48,32 --batches 64,32

Each (agent, size, batch) builds the agent as `shiftnorm-learn-check` trains it (conf/learn_check.yaml's
learner_overrides, fp32 eager unless overrides say otherwise), fits one untimed update, then times
--updates more and prints their median. The batches hold uniform random pixels: an update's cost does
not depend on what the pixels show, and no env has to render at each size. For choosing a budget
(docs/learning-check.md): a run's updates are (frames - seed frames) / (action_repeat * update_every_steps).
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from omegaconf import DictConfig

from shiftnorm.bench.update import ModeRun, make_agent
from shiftnorm.config.compose import CONF_DIR, compose_config
from shiftnorm.data.batch import Batch
from shiftnorm.learn_check import load_check_config


def random_batch(cfg: DictConfig, action_dim: int, seed: int) -> Batch:
    """A batch of ``cfg``'s shapes; its n-step discount and progress follow ``cfg`` (replay, task)."""
    size, batch_size, replay = cfg.env.image_size, cfg.agent.replay.batch_size, cfg.agent.replay
    g = torch.Generator().manual_seed(seed)
    obs = torch.randint(
        0, 256, (batch_size, 3 * cfg.env.frame_stack, size, size), dtype=torch.uint8, generator=g
    )
    frames = 10**5  # past the exploration schedule's start, as in the middle of a run
    return Batch(
        obs=obs,
        action=torch.rand(batch_size, action_dim, generator=g) * 2 - 1,
        reward=torch.rand(batch_size, 1, generator=g),
        discount=torch.full((batch_size, 1), replay.discount**replay.nstep),
        next_obs=torch.roll(obs, 1, 0),
        frames=frames,
        env_steps=frames // cfg.task.action_repeat,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--agents", default="drqv2,shiftnorm")
    parser.add_argument("--sizes", default="48,32", help="image sizes (pixels)")
    parser.add_argument("--batches", default="64,32", help="batch sizes")
    parser.add_argument("--updates", type=int, default=8, help="timed updates each")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides for every agent (default: fp32 eager)")
    parser.add_argument("--action-dim", type=int, default=1, help="the task's (cartpole: 1)")
    args = parser.parse_args()
    action_dim = args.action_dim
    check = load_check_config(CONF_DIR / "learn_check.yaml")
    overrides = args.overrides or ["perf.cpu_mode=manual", "trainer.precision=32-true"]
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads; overrides {overrides}")
    for agent in args.agents.split(","):
        for size in map(int, args.sizes.split(",")):
            for batch_size in map(int, args.batches.split(",")):
                cfg = compose_config(
                    [
                        f"agent={agent}",
                        f"task={check['task']}",
                        f"env.image_size={size}",
                        f"agent.replay.batch_size={batch_size}",
                        *check["learner_overrides"],
                        *overrides,
                    ]
                )
                torch.manual_seed(0)
                run = ModeRun(agent, "fp32", cfg)
                run.agent = make_agent(cfg, (3 * cfg.env.frame_stack, size, size), (action_dim,))
                run.fit([random_batch(cfg, action_dim, 0)])  # warm-up
                times = run.fit([random_batch(cfg, action_dim, i) for i in range(1, args.updates + 1)])
                print(
                    f"{agent:10s} {size:3d} px  batch {batch_size:3d}: {np.median(times):.3f} s/update "
                    f"(median of {len(times)})",
                    flush=True,
                )


if __name__ == "__main__":
    main()
