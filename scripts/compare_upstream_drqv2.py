"""Our DrQ-v2 update against DrQ-v2's own (facebookresearch/drqv2), on the same weights, batches and draws.

    git clone https://github.com/facebookresearch/drqv2 /tmp/drqv2
    python scripts/compare_upstream_drqv2.py --drqv2 /tmp/drqv2 --updates 200

DrQ-v2 at HEAD does not train on current dm_control/Python, but its agent (drqv2.py, utils.py)
imports and updates. Both agents start from the same weights (ours copied into theirs, the layers
map one to one) and get the same replay batches. Every random draw of our update (the two random
shifts, the two noise samples) is recorded and handed to DrQ-v2's in the same order, its shift
converted to its convention ([0, 2 pad] against our [-pad, pad]). Ours runs through Lightning
(manual optimization), as in training; theirs as its train loop calls it.

It prints both agents' critic and actor losses per update, and the largest difference of every
network's weights (the target critic included) from DrQ-v2's, twice: for our update as it is, and
for our update with two computations written as DrQ-v2 writes them, equal in exact arithmetic but
rounded differently (``drqv2_arithmetic``: the random shift's sampling grid and the soft update).
The second should match DrQ-v2 bit for bit; the first shows what rounding alone does. Adam's first
steps are near lr * sign(gradient), so entries whose gradient a rounding tips over end up to 2 lr
apart, and two roundings of one run part from there. Nothing here is needed to train; it is the
evidence that the update is DrQ-v2's, to rerun after changing the agent. fp32, CPU.
"""

from __future__ import annotations

import argparse
import copy
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import torch
import torch.nn.functional as F

import shiftnorm.agents.drqv2 as drqv2_module
from shiftnorm.agents.drqv2 import DrQV2
from shiftnorm.aug.random_shift import RandomShift
from shiftnorm.data.batch import Batch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the tests' harness, shared with this script
from tests.agent_harness import fit_on, random_batch

# DrQ-v2's config (cfgs/config.yaml; cartpole_swingup is "easy": linear(1.0,0.1,100000))
TASK = "cartpole_swingup"  # its stddev_schedule is the config's, DrQ-v2's "easy" one


def our_hyperparameters() -> dict:
    """DrQ-v2's hyperparameters as this project's config holds them (conf/agent/drqv2.yaml and the
    task's stddev_schedule), so the comparison runs on the values training uses, stated once."""
    from omegaconf import OmegaConf

    from shiftnorm.config.compose import compose_config

    model = compose_config(["agent=drqv2", f"task={TASK}"]).agent.model
    return OmegaConf.to_container(model, resolve=True)


def load_upstream(path: Path):
    sys.path.insert(0, str(path))
    import drqv2  # DrQ-v2's own module, from --drqv2
    import utils

    return drqv2, utils


def batches(n: int, size: int, batch_size: int, seed: int) -> list[Batch]:
    """Synthetic replay batches (the tests' random_batch), past the uniform-exploration steps."""
    obs = (9, size, size)
    return [random_batch(obs, 1, batch_size, seed=seed * 100_000 + i, frames=8000 + 16 * i) for i in range(n)]


class Recorder:
    """Wraps torch.randint and torch.randn_like to keep every draw our update makes, unchanged."""

    def __init__(self) -> None:
        self.draws: list[tuple[str, torch.Tensor]] = []
        self.originals = (torch.randint, torch.randn_like)

    def __enter__(self) -> Recorder:
        randint, randn_like = self.originals

        def recording_randint(*args, **kwargs):
            out = randint(*args, **kwargs)
            self.draws.append(("shift", out.clone()))
            return out

        def recording_randn_like(*args, **kwargs):
            out = randn_like(*args, **kwargs)
            self.draws.append(("noise", out.clone()))
            return out

        torch.randint, torch.randn_like = recording_randint, recording_randn_like
        return self

    def __exit__(self, *exc) -> None:
        torch.randint, torch.randn_like = self.originals


@contextmanager
def drqv2_arithmetic(pad: int) -> Iterator[None]:
    """Our update with two computations written as DrQ-v2 writes them, the same in exact arithmetic:
    the random shift's sampling grid (the padded image's first h pixel centres plus (shift + pad) *
    2 / size, against our centres pad..pad+h plus shift * 2 / size; both ~2e-6 pixel off the integer
    positions at 84 px) and the target critic's soft update (tau * w + (1 - tau) * w', against our
    lerp). The draws stay the same."""
    original = RandomShift.forward

    def forward(self: RandomShift, x: torch.Tensor) -> torch.Tensor:
        n, _, h, _ = x.shape
        size = h + 2 * pad
        padded = F.pad(x, (pad, pad, pad, pad), mode="replicate")
        eps = 1.0 / size
        arange = torch.linspace(-1.0 + eps, 1.0 - eps, size, dtype=x.dtype)[:h]
        arange = arange.unsqueeze(0).repeat(h, 1).unsqueeze(2)
        base = torch.cat([arange, arange.transpose(1, 0)], dim=2).unsqueeze(0).repeat(n, 1, 1, 1)
        shift = torch.randint(-pad, pad + 1, (n, 2), device=x.device)
        offset = (shift + pad).to(x.dtype).view(n, 1, 1, 2) * (2.0 / size)
        return F.grid_sample(padded, base + offset, padding_mode="zeros", align_corners=False)

    def drqv2_soft_update(target: torch.nn.Module, online: torch.nn.Module, tau: float) -> None:
        with torch.no_grad():  # DrQ-v2's utils.soft_update_params; ours is target.lerp_(online, tau)
            for t, o in zip(target.parameters(), online.parameters(), strict=True):
                t.copy_(tau * o + (1 - tau) * t)

    soft_update = drqv2_module.soft_update
    RandomShift.forward, drqv2_module.soft_update = forward, drqv2_soft_update
    try:
        yield
    finally:
        RandomShift.forward, drqv2_module.soft_update = original, soft_update


def run_ours(agent: DrQV2, data: list[Batch]) -> tuple[list[tuple[float, float]], list]:
    """Our update through Lightning on ``data`` (the tests' harness: one epoch on the CPU, fp32)."""
    losses: list[tuple[float, float]] = []
    critic_loss, actor_loss = agent.critic_loss, agent.actor_loss

    def keep_critic(*args, **kwargs):
        loss, info = critic_loss(*args, **kwargs)
        losses.append((float(loss.detach()), float("nan")))
        return loss, info

    def keep_actor(*args, **kwargs):
        loss = actor_loss(*args, **kwargs)
        losses[-1] = (losses[-1][0], float(loss.detach()))
        return loss

    agent.critic_loss, agent.actor_loss = keep_critic, keep_actor
    with Recorder() as rec:
        fit_on(agent, data)
    return losses, rec.draws


def run_upstream(drqv2, utils, agent, data: list[Batch], draws: list, pad: int) -> list[tuple[float, float]]:
    """DrQ-v2's DrQV2Agent.update on the same batches, its randint and _standard_normal replaced by
    our recorded draws, in the order it makes them."""
    queue = list(draws)

    def replay_randint(low, high, size, device=None, dtype=None):
        kind, ours = queue.pop(0)
        assert kind == "shift" and (low, high) == (0, 2 * pad + 1), (kind, low, high)
        return (ours + pad).to(dtype or torch.int64).view(size)  # theirs: [0, 2 pad], ours [-pad, pad]

    def replay_normal(shape, dtype=None, device=None):
        kind, ours = queue.pop(0)
        assert kind == "noise" and tuple(ours.shape) == tuple(shape), (kind, ours.shape, shape)
        return ours.clone()

    losses = []
    randint, standard_normal = torch.randint, utils._standard_normal
    torch.randint, utils._standard_normal = replay_randint, replay_normal
    try:
        for b in data:
            one = iter(
                [(b.obs.numpy(), b.action.numpy(), b.reward.numpy(), b.discount.numpy(), b.next_obs.numpy())]
            )
            metrics = agent.update(one, b.env_steps)
            losses.append((metrics["critic_loss"], metrics["actor_loss"]))
    finally:
        torch.randint, utils._standard_normal = randint, standard_normal
    assert not queue, f"{len(queue)} recorded draws left over"
    return losses


def copy_ours_into_theirs(ours: DrQV2, theirs) -> None:
    """Layer by layer: encoder.convnet, actor.trunk/policy and critic.trunk/q1/q2 are DrQ-v2's
    encoder.convnet, actor.trunk/policy and critic.trunk/Q1/Q2, the same shapes in the same order."""
    pairs = [
        (ours.encoder.convnet, theirs.encoder.convnet),
        (ours.actor, theirs.actor),
        (ours.critic, theirs.critic),
        (ours.critic_target, theirs.critic_target),
    ]
    with torch.no_grad():
        for a, b in pairs:
            pa, pb = list(a.parameters()), list(b.parameters())
            assert [p.shape for p in pa] == [p.shape for p in pb], (type(a), type(b))
            for x, y in zip(pa, pb, strict=True):
                y.copy_(x)


def max_abs_difference(a: torch.nn.Module, b: torch.nn.Module) -> float:
    pairs = zip(a.parameters(), b.parameters(), strict=True)
    return max(float((x - y).detach().abs().max()) for x, y in pairs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--drqv2", type=Path, required=True, help="a clone of facebookresearch/drqv2")
    parser.add_argument("--updates", type=int, default=100)
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--hidden-dim", type=int, help="default: the config's (Table 3: 1024)")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    drqv2, utils = load_upstream(args.drqv2)
    torch.manual_seed(args.seed)
    hyper = our_hyperparameters()
    schedule = hyper["stddev_schedule"]
    ours = DrQV2(
        obs_shape=(9, 84, 84),  # DrQ-v2's encoder fixes 84x84 (repr_dim 32 * 35 * 35)
        action_shape=(1,),
        lr=hyper["lr"],
        feature_dim=hyper["feature_dim"],
        hidden_dim=args.hidden_dim or hyper["hidden_dim"],
        critic_target_tau=hyper["critic_target_tau"],
        stddev_schedule=schedule,
        stddev_clip=hyper["stddev_clip"],
        num_expl_steps=0,
        shift_pad=hyper["shift_pad"],
        log_every_frames=10**9,
    )
    initial = copy.deepcopy(ours)  # the starting weights, for each DrQ-v2 agent below

    def upstream_agent():
        theirs = drqv2.DrQV2Agent(
            obs_shape=(9, 84, 84),
            action_shape=(1,),
            device="cpu",
            lr=hyper["lr"],
            feature_dim=hyper["feature_dim"],
            hidden_dim=args.hidden_dim or hyper["hidden_dim"],
            critic_target_tau=hyper["critic_target_tau"],
            num_expl_steps=0,
            update_every_steps=1,  # the caller decides when to update; here every batch
            stddev_schedule=f"linear({schedule['init']},{schedule['final']},{schedule['duration_steps']})",
            stddev_clip=hyper["stddev_clip"],
            use_tb=True,
        )
        copy_ours_into_theirs(initial, theirs)
        return theirs

    data = batches(args.updates, 84, args.batch_size, args.seed)
    same_grid = copy.deepcopy(initial)
    torch.manual_seed(args.seed + 1)
    ours_losses, draws = run_ours(ours, data)
    theirs = upstream_agent()
    their_losses = run_upstream(drqv2, utils, theirs, data, draws, hyper["shift_pad"])
    torch.manual_seed(args.seed + 1)
    with drqv2_arithmetic(hyper["shift_pad"]):
        same_grid_losses, same_draws = run_ours(same_grid, data)
    assert all(torch.equal(a, b) for (_, a), (_, b) in zip(draws, same_draws, strict=True))

    print(f"{'update':>6} {'critic ours':>14} {'critic DrQ-v2':>14} {'actor ours':>12} {'actor DrQ-v2':>12}")
    for i, ((c, a), (tc, ta)) in enumerate(zip(ours_losses, their_losses, strict=True)):
        if i < 3 or i == len(data) - 1 or (i + 1) % max(1, len(data) // 5) == 0:
            print(f"{i + 1:>6} {c:>14.8f} {tc:>14.8f} {a:>12.8f} {ta:>12.8f}")
    for label, losses in (("ours", ours_losses), ("ours, DrQ-v2's arithmetic", same_grid_losses)):
        worst = max(
            max(abs(c - tc), abs(a - ta)) / max(abs(tc), abs(ta), 1e-12)
            for (c, a), (tc, ta) in zip(losses, their_losses, strict=True)
        )
        print(
            f"{label}: largest relative difference of a loss from DrQ-v2's, {len(data)} updates: {worst:.2e}"
        )
    print(f"weights' largest absolute difference from DrQ-v2's after {len(data)} updates (lr {hyper['lr']}):")
    for name in ("encoder", "actor", "critic", "critic_target"):
        diff = max_abs_difference(getattr(ours, name), getattr(theirs, name))
        same = max_abs_difference(getattr(same_grid, name), getattr(theirs, name))
        print(f"  {name:>13}: ours {diff:.2e}; with DrQ-v2's arithmetic {same:.2e}")


if __name__ == "__main__":
    main()
