"""Published numbers printed beside ours, from the CSV files in ``data/``.

- ``paper_table2.csv``: the ShiftNorm paper's Table 2 (mean ± std at "100K/500K steps").
- ``drqv2_published.csv``: DrQ-v2's published learning curves (facebookresearch/drqv2), mean ±
  population std over ``n`` seeds at env frames; 980k stands for 1M where a curve has no 1M point.
  They come from DrQ-v2's own settings (``drqv2_settings``), which differ from the paper's Table 3
  (``paper_settings``) on the walkers' batch and n-step and on hopper_hop's action repeat.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from shiftnorm.paper import PAPER_AGENTS, PAPER_TASKS  # noqa: F401 - re-exported for the report's modules

DATA_DIR = Path(__file__).resolve().parent / "data"
# Table 3: action repeat 2, hopper_hop 4; converts the paper's steps to frames on DrQ-v2's curves.
PAPER_DEFAULT_ACTION_REPEAT = 2
PAPER_ACTION_REPEAT = {"hopper_hop": 4}  # the tasks that leave the default
PAPER_BATCH_SIZE, PAPER_NSTEP = 256, 3  # Table 3, every task
# DrQ-v2's curves were trained with its repository's configs (facebookresearch/drqv2): cfgs/config.yaml
# has action_repeat 2, batch_size 256, nstep 3; cfgs/task/walker_{walk,run,stand}.yaml override
# batch_size 512 and nstep 1, and no task overrides action_repeat (hopper_hop included).
DRQV2_ACTION_REPEAT = 2
# task -> (batch_size, nstep)
DRQV2_REPLAY = {"walker_walk": (512, 1), "walker_run": (512, 1), "walker_stand": (512, 1)}
DRQV2_DEFAULT_REPLAY = (256, 3)
# How far before a frame budget a published curve point may lie and still stand for it (980k for 1M).
CURVE_TOLERANCE_FRAMES = 20_000


@dataclass(frozen=True)
class Published:
    mean: float
    std: float
    n: int | None = None  # seeds, where the source says
    frames: int | None = None  # the curve point's frame (DrQ-v2 curves)


@dataclass(frozen=True)
class Settings:
    """The training settings behind a reference number that differ between the two sources."""

    batch_size: int
    nstep: int
    action_repeat: int

    def __str__(self) -> str:
        return f"batch {self.batch_size}, n-step {self.nstep}, action repeat {self.action_repeat}"


def paper_action_repeat(task: str) -> int:
    return PAPER_ACTION_REPEAT.get(task, PAPER_DEFAULT_ACTION_REPEAT)


def paper_settings(task: str) -> Settings:
    return Settings(PAPER_BATCH_SIZE, PAPER_NSTEP, paper_action_repeat(task))


def drqv2_settings(task: str) -> Settings:
    return Settings(*DRQV2_REPLAY.get(task, DRQV2_DEFAULT_REPLAY), DRQV2_ACTION_REPEAT)


def _rows(name: str) -> list[dict[str, str]]:
    with (DATA_DIR / name).open(newline="") as f:
        return list(csv.DictReader(f))


@cache
def paper_table2() -> dict[tuple[str, str, int], Published]:
    """(agent, task, budget_steps) -> the paper's mean ± std."""
    return {
        (r["agent"], r["task"], int(r["budget_steps"])): Published(float(r["mean"]), float(r["std"]))
        for r in _rows("paper_table2.csv")
    }


@cache
def drqv2_curves() -> dict[str, dict[int, Published]]:
    """task -> frames -> DrQ-v2's published mean ± std."""
    out: dict[str, dict[int, Published]] = {}
    for r in _rows("drqv2_published.csv"):
        frames = int(r["frames"])
        out.setdefault(r["task"], {})[frames] = Published(
            float(r["mean"]), float(r["std"]), int(r["n"]), frames
        )
    return out


def drqv2_curve_at(task: str, frames: int) -> Published | None:
    """The published DrQ-v2 point at ``frames``, or the last one at most CURVE_TOLERANCE_FRAMES before."""
    points = drqv2_curves().get(task, {})
    near = [f for f in points if frames - CURVE_TOLERANCE_FRAMES <= f <= frames]
    return points[max(near)] if near else None
