"""OpenMP's wait policy on a shared machine: one training alone, and two at once on the same cores.

OpenMP reads ``OMP_WAIT_POLICY`` once, when the library starts, so each case is a fresh process:
this bench's own update and end-to-end sections for one agent in fp32, run alone ("quiet") and as two
identical processes at the same time ("loaded"), with ``PASSIVE`` (shiftnorm's default: idle threads
sleep), unset (GNU OpenMP's own default: spin for a while, then sleep) and ``ACTIVE`` (spin). A case's
figure is the median over its processes; the ratios are against PASSIVE, quiet.
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

log = logging.getLogger("shiftnorm.bench.threads")

# The settings compared, as the environment each case's processes get (other values removed).
# unset: GNU OpenMP's own default (spin 300000 rounds, then sleep); GOMP_SPINCOUNT shortens the spin.
POLICIES: dict[str, dict[str, str]] = {
    "PASSIVE": {"OMP_WAIT_POLICY": "PASSIVE"},
    "unset": {},
    "ACTIVE": {"OMP_WAIT_POLICY": "ACTIVE"},
    "spin 10k": {"GOMP_SPINCOUNT": "10000"},
}
LOADS = {"quiet": 1, "loaded": 2}  # processes at once


def _child_command(agent: str, task: str, batch_size: int, updates: int, out: Path) -> list[str]:
    return [
        sys.executable, "-m", "shiftnorm.bench", "--skip", "env,replay", "--agents", agent, "--modes", "fp32",
        "--e2e-modes", "fp32", "--task", task, "--batch-size", str(batch_size), "--updates", str(updates),
        "--e2e-updates", str(updates), "--e2e-batch-size", str(batch_size), "--replay-steps", "60",
        "--json", str(out),
    ]  # fmt: skip


def _figures(path: Path) -> dict[str, float | None]:
    result = json.loads(path.read_text())
    update = next(r for r in result["updates"]["rows"] if r["mode"] == "fp32")
    e2e = next(r for r in result["e2e"]["rows"] if r["mode"] == "fp32")
    return {"seconds_per_update": update["seconds_per_update"], "e2e_frames_per_s": e2e.get("frames_per_s")}


def _median(values: list[float | None]) -> float | None:
    known = sorted(v for v in values if v is not None)
    if not known:
        return None
    mid = len(known) // 2
    return known[mid] if len(known) % 2 else (known[mid - 1] + known[mid]) / 2


def bench_threads(agent: str, task: str, batch_size: int, updates: int) -> dict[str, Any]:
    """Seconds per update and end-to-end frames/s per (wait policy, load), with ratios to PASSIVE quiet."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="shiftnorm-threads-") as tmp:
        for name, settings in POLICIES.items():
            for load, processes in LOADS.items():
                env = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")}
                env |= settings
                outs = [Path(tmp) / f"{name}-{load}-{i}.json" for i in range(processes)]
                log.info("threads: %s, %s (%d process(es) at once)", name, load, processes)
                procs = [
                    subprocess.Popen(
                        _child_command(agent, task, batch_size, updates, out),
                        env=env,
                        stdout=subprocess.DEVNULL,
                        stderr=subprocess.PIPE,
                        text=True,
                    )
                    for out in outs
                ]
                errors = [p.communicate()[1] for p in procs]
                failed = [e for p, e in zip(procs, errors, strict=True) if p.returncode]
                if failed:
                    rows.append({"policy": name, "load": load, "status": failed[0].strip().splitlines()[-1]})
                    continue
                figures = [_figures(out) for out in outs]
                rows.append(
                    {
                        "policy": name,
                        "load": load,
                        "status": "ok",
                        "processes": processes,
                        "seconds_per_update": _median([f["seconds_per_update"] for f in figures]),
                        "e2e_frames_per_s": _median([f["e2e_frames_per_s"] for f in figures]),
                    }
                )
    base = next(
        (r for r in rows if r["policy"] == "PASSIVE" and r["load"] == "quiet" and r["status"] == "ok"), None
    )
    for row in rows:
        if base is None or row["status"] != "ok":
            continue
        for key in ("seconds_per_update", "e2e_frames_per_s"):
            if row[key] is not None and base[key]:
                row[f"{key}_ratio"] = round(row[key] / base[key], 3)
    return {
        "agent": agent,
        "batch_size": batch_size,
        "updates": updates,
        "baseline": "PASSIVE quiet",
        "rows": rows,
    }
