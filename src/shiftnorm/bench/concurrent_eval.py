"""Evaluation in the loop or on its own thread (``perf.concurrent_eval``): end-to-end frames/s.

The same short real run twice, evaluations included (the e2e section has none): sequential, then
concurrent. The figure is the run's env frames over the wall time of its whole fit, so the time an
evaluation holds up the loop counts; both runs start and end the same way. Each case also reports its
eval returns, which must be equal (the concurrent evaluation acts with the weights of its frame).
"""

from __future__ import annotations

import logging
import time
from typing import Any

import lightning as L
from torch.utils.data import DataLoader

from shiftnorm.bench.e2e import e2e_config
from shiftnorm.bench.measure import with_ratios
from shiftnorm.bench.trainer import bench_trainer

log = logging.getLogger("shiftnorm.bench.concurrent_eval")


class EvalLog(L.Callback):
    """(frame, mean return) of each evaluation as it reaches the agent (its ``last_eval``)."""

    def __init__(self) -> None:
        self.returns: list[tuple[int, float]] = []

    def on_train_batch_end(self, trainer: L.Trainer, pl_module: Any, *args: Any) -> None:
        ev = pl_module.last_eval
        if ev is not None and (not self.returns or self.returns[-1][0] != ev["frame"]):
            self.returns.append((ev["frame"], ev["episode_reward"]))


CASES = {"sequential": False, "concurrent": True}


def bench_concurrent_eval(
    agent_name: str, task: str, batch_size: int | None, updates: int, seed_frames: int, episodes: int
) -> dict[str, Any]:
    """Frames/s of one fp32 run with an evaluation (``episodes`` episodes) at its start, middle and end."""
    from shiftnorm.train import build

    rows: list[dict[str, Any]] = []
    for case, concurrent in CASES.items():
        cfg = e2e_config(agent_name, "fp32", task, batch_size, updates, seed_frames, 100_000)
        cfg.eval_every_frames = max(cfg.task.num_train_frames // 2, 1)
        cfg.num_eval_episodes = episodes
        cfg.video.enabled = False
        cfg.perf.concurrent_eval = concurrent
        agent, stream = build(cfg)
        evals = EvalLog()
        started = time.perf_counter()
        bench_trainer(str(cfg.trainer.precision), [evals]).fit(agent, DataLoader(stream, batch_size=None))
        stream.close()
        seconds = time.perf_counter() - started
        returns = evals.returns
        rows.append(
            {
                "case": case,
                "frames": stream.frames,
                "seconds": seconds,
                "frames_per_s": stream.frames / seconds,
                "eval_returns": returns,
            }
        )
        log.info("concurrent eval: %s %.1f frames/s, evals %s", case, rows[-1]["frames_per_s"], returns)
    with_ratios(rows, "frames_per_s", rows[0]["frames_per_s"])
    return {
        "agent": agent_name,
        "task": task,
        "updates": updates,
        "episodes_per_eval": episodes,
        "same_returns": rows[0]["eval_returns"] == rows[1]["eval_returns"],
        "rows": rows,
    }
