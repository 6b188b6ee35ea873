"""How many of an observation's pixels the cartpole's pole changes, per image size and render effects.

    python scripts/pole_visibility.py --sizes 32,48 --states 360 [--seed 2] [--picture out.png]

A thin pole (~1 px wide at 32x32) can fall between pixel centres when MuJoCo's offscreen anti-aliasing
(multisampling) is off, and then the agent's frame shows little of it. For each image size and set of
render effects this script sweeps the pole's angle over a full turn in ``--states`` equal steps (the
cart at a uniform random position in [-0.8, 0.8] m each time) and renders each state twice: as the
agent sees it, and with the pole hidden (its geom moved to a group MuJoCo does not draw). The pixels that
differ (summed |RGB difference| over 30 of 765) are the pole's, its floor reflection included where
reflections are on. It prints their mean, their fewest, and the same within 15 degrees of upright, where
the task's reward is (docs/learning-check.md, "32 px without anti-aliasing thins the pole").
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np

from shiftnorm.bench.env import RENDER_SETTINGS
from shiftnorm.envs.dmc import DMCPixels

# MuJoCo's default visual option draws geom groups 0-2; a geom moved to group 3 is not drawn
HIDDEN_GEOM_GROUP = 3
CHANGED = 30  # summed |RGB difference| a pixel must exceed to count as the pole's


def pole_pixels(
    size: int, effects: str, states: int, seed: int
) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Per state, the pole's angle from upright (degrees, in [-180, 180)) and how many pixels it
    changes; and six of the frames."""
    env = DMCPixels("cartpole_swingup", seed, image_size=size, render=RENDER_SETTINGS[effects])
    physics = env.physics
    pole = physics.model.name2id("pole_1", "geom")
    group = int(physics.model.geom_group[pole])
    rng = np.random.default_rng(seed)
    env.reset()
    angles = np.arange(states) * 360.0 / states - 180.0
    counts, frames = [], []
    for i, angle in enumerate(angles):
        physics.named.data.qpos["slider"] = rng.uniform(-0.8, 0.8)
        physics.named.data.qpos["hinge_1"] = np.deg2rad(angle)  # 0 = upright
        physics.forward()
        seen = env.render_view(size).astype(np.int32)  # the frame an observation stacks, (H, W, 3)
        physics.model.geom_group[pole] = HIDDEN_GEOM_GROUP
        without = env.render_view(size).astype(np.int32)
        physics.model.geom_group[pole] = group
        counts.append(int((np.abs(seen - without).sum(axis=-1) > CHANGED).sum()))
        if i % max(1, states // 6) == 0:
            frames.append(seen.astype(np.uint8))
    return angles, np.asarray(counts), frames


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--sizes", default="32,48")
    parser.add_argument(
        "--effects",
        default="no_shadows,no_shadows_reflections,no_shadows_reflections_msaa",
        help=f"render settings (shiftnorm.bench.env): {', '.join(RENDER_SETTINGS)}",
    )
    parser.add_argument("--states", type=int, default=360)
    parser.add_argument("--seed", type=int, default=2)
    parser.add_argument("--picture", default=None, help="write the frames, one row per setting, to this PNG")
    args = parser.parse_args()
    rows = []
    print(
        "size  effects                      pole pixels: mean  fewest   within 15 deg of upright: mean fewest"
    )
    for size in (int(s) for s in args.sizes.split(",")):
        for effects in args.effects.split(","):
            angles, counts, frames = pole_pixels(size, effects, args.states, args.seed)
            upright = counts[np.abs(angles) <= 15.0]
            print(
                f"{size:4d}  {effects:27s}  {counts.mean():17.1f}  {counts.min():6d}"
                f"   {upright.mean():30.1f}  {upright.min():6d}"
            )
            rows.append((size, np.concatenate(frames, axis=1)))
    if args.picture:
        from PIL import Image

        height = 3 * max(size for size, _ in rows)  # every row scaled to the same height, pixels kept square
        scaled = [
            np.asarray(Image.fromarray(r).resize((r.shape[1] * height // s, height), Image.NEAREST))
            for s, r in rows
        ]
        width = max(r.shape[1] for r in scaled)
        Image.fromarray(
            np.concatenate([np.pad(r, ((0, 4), (0, width - r.shape[1]), (0, 0))) for r in scaled], axis=0)
        ).save(args.picture)
        print(
            f"frames: {args.picture} (rows: "
            + ", ".join(f"{s} px {e}" for s in args.sizes.split(",") for e in args.effects.split(","))
            + ")"
        )


if __name__ == "__main__":
    main()
