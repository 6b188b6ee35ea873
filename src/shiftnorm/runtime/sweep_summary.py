"""A local or cluster sweep (``shiftnorm-train -m``) goes on past a failing cell and ends with a
summary of the cells that failed, and why, and a non-zero exit.

Hydra's own behaviour would be: a cell's ``sys.exit`` (bad input, exit 2) ends the whole sweep at that
cell, and an exception is raised only after every cell ran, as a bare traceback. Here each cell's
task function returns its outcome (``run_cell``); ``SweepSummary``, a Hydra callback
(conf/config.yaml), writes one JSON line per cell into the sweep folder as the cell ends (in the
cell's own process, which for submitit is a job on another machine) and prints the summary once the
launcher is done. A stop signal still ends the sweep: the user or the scheduler asked for it.
"""

from __future__ import annotations

import json
import logging
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hydra.core.hydra_config import HydraConfig
from hydra.core.utils import JobReturn, JobStatus
from hydra.experimental.callback import Callback
from hydra.types import RunMode
from omegaconf import DictConfig

log = logging.getLogger(__name__)
CELLS_FILE = "cells.jsonl"


class BadInput(SystemExit):
    """Bad input found before anything was written (its lines are already printed): exit code 2."""

    def __init__(self, message: str) -> None:
        super().__init__(2)
        self.message = message


def in_multirun() -> bool:
    return HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN


def run_cell(train: Callable[[], Any]) -> dict[str, Any]:
    """One sweep cell: its outcome as a record, whatever happened, except a stop signal."""
    try:
        outcome = train()
    except BadInput as exc:
        return {"status": "BAD_INPUT", "exit_code": 2, "reason": exc.message}
    except Exception as exc:  # one cell's crash must not end the other cells
        log.exception("this cell failed")
        return {"status": "FAILED", "exit_code": 1, "reason": f"{exc.__class__.__name__}: {exc}"[:2000]}
    if outcome.status == "KILLED":
        sys.exit(outcome.exit_code)  # a stop signal stops the sweep, as it stops a run
    reason = "" if outcome.status == "FINISHED" else f"MLflow run {outcome.run_id} (its error tag)"
    return {"status": outcome.status, "exit_code": outcome.exit_code, "reason": reason}


def _cells_file(sweep_dir: str | Path) -> Path:
    return Path(str(sweep_dir)) / CELLS_FILE


class SweepSummary(Callback):
    def on_job_end(self, config: DictConfig, job_return: JobReturn, **kwargs: Any) -> None:
        if config.hydra.mode != RunMode.MULTIRUN:
            return
        if job_return.status == JobStatus.COMPLETED and isinstance(job_return._return_value, dict):
            record = dict(job_return._return_value)
        else:  # an exception Hydra caught (not one of run_cell's)
            record = {"status": "FAILED", "exit_code": 1, "reason": repr(job_return._return_value)[:2000]}
        record |= {"job": config.hydra.job.num, "overrides": list(config.hydra.overrides.task)}
        path = _cells_file(Path(config.hydra.runtime.output_dir).parent)
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("a") as f:  # one short line per cell, appended: cells may end at once
            f.write(json.dumps(record) + "\n")

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        path = _cells_file(config.hydra.sweep.dir)
        cells = [json.loads(line) for line in path.read_text().splitlines()] if path.is_file() else []
        failed = [c for c in sorted(cells, key=lambda c: c["job"]) if c["status"] != "FINISHED"]
        print(f"shiftnorm-train: sweep of {len(cells)} cells, {len(failed)} failed ({path})", flush=True)
        shared = set.intersection(*(set(c["overrides"]) for c in cells)) if len(cells) > 1 else set()
        for cell in failed:  # each named by the overrides that tell it apart from the other cells
            overrides = " ".join(o for o in cell["overrides"] if o not in shared)
            print(f"  #{cell['job']} {overrides}: {cell['status']} {cell['reason']}", flush=True)
        if failed:
            sys.exit(1)
