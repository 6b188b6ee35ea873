"""The commands that only read or prepare an MLflow store start without Lightning and torch.

Importing Lightning costs a process ~5 s (torchmetrics, scipy, torch._dynamo: inside the library).
The DVC pipeline's stages, the report, the learning check's judge and a sweep's preflight each start
a process of their own, often many per `dvc repro`; none of them trains, so none should pay that.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

LIGHT_COMMANDS = [
    "shiftnorm.pipeline.cli",  # shiftnorm-pipeline: the DVC stages
    "shiftnorm.report.cli",  # shiftnorm-report
    "shiftnorm.learn_check",  # shiftnorm-learn-check (its runs are shiftnorm-train processes)
    "shiftnorm.runtime.sweep_preflight",
    "shiftnorm.runtime.tracking",
]

PROBE = """
import importlib, json, sys
importlib.import_module(sys.argv[1])
print(json.dumps([m for m in ("lightning", "torch", "mlflow") if m in sys.modules]))
"""


@pytest.mark.parametrize("module", LIGHT_COMMANDS)
def test_a_store_command_imports_neither_lightning_nor_torch(module: str) -> None:
    done = subprocess.run([sys.executable, "-c", PROBE, module], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    heavy = set(json.loads(done.stdout.strip().splitlines()[-1])) & {"lightning", "torch"}
    assert not heavy, f"importing {module} imports {sorted(heavy)}"


def test_the_probe_sees_lightning_where_it_is_imported() -> None:
    """The probe itself can fail: the training entry point does import Lightning."""
    done = subprocess.run([sys.executable, "-c", PROBE, "shiftnorm.train"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "lightning" in json.loads(done.stdout.strip().splitlines()[-1])
