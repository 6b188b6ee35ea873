"""Before a sweep submits anything: is the scheduler there, does the partition exist, does the
tracking server answer? One line naming what failed, exit code 2, nothing submitted or written.

Without this, a Slurm grid with a typo in its partition fails inside ``sbatch`` with a traceback, and
one with an unreachable tracking server submits every job only for each to fail on its own.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from shiftnorm.runtime.tracking import check_tracking_server


def slurm_problem(partition: str | None, timeout_s: float = 30.0) -> str | None:
    """None if Slurm's controller answers and ``partition`` (None: the default one) exists."""
    if shutil.which("sinfo") is None:
        return "Slurm is not reachable: no sinfo on PATH (hydra/launcher=slurm submits with sbatch)"
    try:
        done = subprocess.run(
            ["sinfo", "--noheader", "--format=%P"], capture_output=True, text=True, timeout=timeout_s
        )
    except subprocess.TimeoutExpired:
        return f"Slurm is not reachable: sinfo did not answer in {timeout_s:.0f} s"
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["no output"])[-1]
        return f"Slurm is not reachable: sinfo failed ({last})"
    names = [p.rstrip("*") for p in done.stdout.split()]
    if partition is not None and partition not in names:
        return f"hydra.launcher.partition={partition!r}: no such Slurm partition; this cluster has {names}"
    return None


class SweepPreflight(Callback):
    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        problems = []
        launcher = config.hydra.launcher
        if "SlurmLauncher" in str(launcher.get("_target_", "")):
            problems.append(slurm_problem(launcher.get("partition")))
        uri = config.mlflow.get("tracking_uri") or os.environ.get("MLFLOW_TRACKING_URI")
        if uri:
            problems.append(check_tracking_server(str(uri)))
        for line in filter(None, problems):
            print(f"shiftnorm-train: {line}", file=sys.stderr, flush=True)
        if any(problems):
            sys.exit(2)
