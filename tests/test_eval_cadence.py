"""One reading of the paper's "environment steps" (agent steps): F.1's evaluation every 20000 of
them, and Table 2's 100k/500k-step budgets on evaluation points, for every task's action repeat."""

from __future__ import annotations

from pathlib import Path

import pytest

from shiftnorm.config.compose import CONF_DIR

from .conftest import compose_config

TASKS = sorted(p.stem for p in Path(CONF_DIR, "task").glob("*.yaml"))


@pytest.mark.parametrize("task", TASKS)
def test_evaluation_every_20000_env_steps_and_table2_budgets_on_evaluation_points(task):
    cfg = compose_config([f"task={task}"])
    repeat = cfg.task.action_repeat
    assert cfg.eval_every_frames == 20_000 * repeat  # hopper_hop (repeat 4): 80000 frames
    for steps in (100_000, 500_000):  # Table 2: evaluated exactly there, not one interval before
        assert (steps * repeat) % cfg.eval_every_frames == 0


def test_an_explicit_cadence_in_frames_still_wins():
    assert compose_config(["task=hopper_hop", "eval_every_frames=1000"]).eval_every_frames == 1000
