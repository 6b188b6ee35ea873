"""Jobs of a sweep starting together against one new SQLite store: each gets the experiment, none
crashes in MLflow's schema migration (without the lock, 4 processes at once failed in alembic:
"Online migration expected to match one row", in 3 of 3 trials)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

START_TOGETHER = """
import os, sys, time
from pathlib import Path
from shiftnorm.runtime.tracking import ensure_experiment
barrier = Path(sys.argv[2])
(barrier / str(os.getpid())).touch()
while len(list(barrier.iterdir())) < int(sys.argv[3]):  # every process imported: begin together
    time.sleep(0.001)
print("experiment", ensure_experiment(f"sqlite:///{sys.argv[1]}", "shiftnorm", None))
"""
JOBS = 4


@pytest.mark.system
def test_processes_creating_one_new_sqlite_store_at_once_all_get_the_experiment(tmp_path: Path) -> None:
    db, barrier = tmp_path / "store" / "mlflow.db", tmp_path / "ready"
    barrier.mkdir()
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", START_TOGETHER, str(db), str(barrier), str(JOBS)],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for _ in range(JOBS)
    ]
    outs = [p.communicate(timeout=120)[0] for p in procs]
    assert all(p.returncode == 0 for p in procs), "\n".join(o[-1500:] for o in outs)
    ids = {o.strip().splitlines()[-1] for o in outs}
    assert len(ids) == 1 and next(iter(ids)).startswith("experiment "), ids
