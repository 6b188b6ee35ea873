"""PROJECTION, not a measurement: the paper grid's hours on this machine, from the e2e figures."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from omegaconf import OmegaConf

from shiftnorm.config.compose import CONF_DIR, compose_config
from shiftnorm.paper import DMC_EPISODE_FRAMES, PAPER_AGENTS, PAPER_TASKS

PAPER_SEEDS = 5  # F.1


def project_grid(e2e: dict[str, Any], env: dict[str, Any] | None) -> dict[str, Any]:
    """PROJECTION, not a measurement: the paper grid's hours on this machine from the e2e figures.

    hours = frames * (1 / e2e_frames_per_s + eval_frames_per_train_frame / env_frames_per_s) / 3600,
    per agent, one run at a time. Assumes every task trains as fast as the benchmarked one (action
    repeat, rendering cost and episode length differ per task) and that acting cost is negligible
    in evaluation; these inputs are all recorded in the result.
    """
    # the paper's tasks only: conf/task also holds the learning check's own (reacher_dense, point_mass_dense)
    task_dir = Path(CONF_DIR, "task")
    tasks = {name: int(OmegaConf.load(task_dir / f"{name}.yaml").num_train_frames) for name in PAPER_TASKS}
    cfg = compose_config([])
    frames_per_agent = PAPER_SEEDS * sum(tasks.values())
    eval_fraction = cfg.num_eval_episodes * DMC_EPISODE_FRAMES / cfg.eval_every_frames
    env_fps = env["rows"][0]["env_frames_per_s"] if env else None  # full effects: the paper's pixels
    rows = []
    for r in e2e["rows"]:
        if r["status"] != "ok" or r["agent"] not in PAPER_AGENTS:
            continue
        train_h = frames_per_agent / r["frames_per_s"] / 3600
        eval_h = eval_fraction * frames_per_agent / env_fps / 3600 if env_fps else None
        rows.append(
            {
                "agent": r["agent"],
                "mode": r["mode"],
                "train_hours": train_h,
                "eval_hours": eval_h,
                "total_hours": train_h + (eval_h or 0.0),
            }
        )
    return {
        "kind": "PROJECTION from the measured figures above, not a measurement",
        "frames_per_agent": frames_per_agent,
        "tasks": tasks,
        "seeds": PAPER_SEEDS,
        "eval_frames_per_train_frame": eval_fraction,
        "env_frames_per_s_used_for_eval": env_fps,
        "rows": rows,
        "agents_not_measured": [a for a in PAPER_AGENTS if a not in {r["agent"] for r in rows}],
    }
