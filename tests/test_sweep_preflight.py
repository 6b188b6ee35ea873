"""A sweep that cannot work says so in one line, exit code 2, before it submits or writes anything.

(A partition that does not exist needs a running Slurm: scripts/cluster/smoke.sh checks that case
against the real cluster.)
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.system  # starts shiftnorm-train as a process


def sweep(cwd: Path, *overrides: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    base = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    return subprocess.run(
        [sys.executable, "-m", "shiftnorm.train", "-m", *overrides],
        cwd=cwd,
        env={**base, "MUJOCO_GL": "egl", **(env or {})},
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_slurm_unreachable_is_one_line_before_anything_is_submitted(tmp_path):
    # a controller that is down: a valid slurm.conf naming a port nothing listens on (sinfo gives up
    # in ~9 s; a missing slurm.conf instead makes sinfo retry for 60 s, past the preflight's 30 s)
    conf = tmp_path.parent / f"{tmp_path.name}-slurm.conf"  # outside tmp_path, which must stay empty
    conf.write_text(
        "ClusterName=nowhere\nSlurmctldHost=localhost(127.0.0.1)\nSlurmctldPort=9\n"
        "NodeName=localhost CPUs=1\nPartitionName=debug Nodes=localhost Default=YES\n"
    )
    done = sweep(tmp_path, "hydra/launcher=slurm", "seed=1,2", env={"SLURM_CONF": str(conf)})
    assert done.returncode == 2, done.stderr[-2000:]
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("shiftnorm-train: Slurm is not reachable: "), lines
    assert list(tmp_path.iterdir()) == []  # no multirun/ folder, no job files, no MLflow store


def test_an_unreachable_tracking_server_stops_the_sweep_before_its_first_cell(tmp_path):
    done = sweep(tmp_path, "seed=1,2", "mlflow.tracking_uri=http://127.0.0.1:9")
    assert done.returncode == 2, done.stderr[-2000:]
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    expected = "shiftnorm-train: MLflow tracking server http://127.0.0.1:9 is unreachable"
    assert lines[0].startswith(expected), lines
    assert list(tmp_path.iterdir()) == []
