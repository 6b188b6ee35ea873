"""The report's "Environments" section: which library versions, CPU, GPU and code produced the runs
(metrics.json's ``environment``, from each run's env.* tags), and a warning when cells came from
different ones: rounding alone can change a run (docs/learning-check.md)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

# what can change a run's numbers; the overrides are left out (they differ by seed and cell)
KEYS = ("python", "torch", "mujoco", "dm-control", "numpy", "lightning", "lock_sha256", "cpu", "cpu_flags",
        "gpu", "gpu_driver", "cuda", "git_commit", "git_dirty")  # fmt: skip


def fingerprint(environment: dict[str, Any]) -> tuple[tuple[str, str], ...]:
    return tuple((k, str(environment[k])) for k in KEYS if k in environment)


def environment_section(runs: Sequence[Any]) -> list[str]:
    """Markdown lines; ``runs`` have ``name`` and ``environment`` (None when not recorded)."""
    groups: dict[tuple, list[str]] = {}
    unrecorded = []
    for run in runs:
        if run.environment is None:
            unrecorded.append(run.name)
        else:
            groups.setdefault(fingerprint(run.environment), []).append(run.name)
    out = ["## Environments", ""]
    if not groups:
        return [*out, "No run recorded its environment (runs written before environments were recorded).", ""]
    if len(groups) > 1:
        differ = sorted({k for g in groups for k, v in g if any(dict(h).get(k) != v for h in groups)})
        out += [
            f"**Warning: the runs come from {len(groups)} different environments** (they differ in "
            f"{', '.join(differ)}); numbers of different cells may differ by rounding alone.",
            "",
        ]
    for i, (env, names) in enumerate(sorted(groups.items(), key=lambda g: -len(g[1])), start=1):
        described = ", ".join(f"{k} {v}" for k, v in env)
        out.append(f"{i}. {len(names)} run(s): {described}. Runs: {', '.join(names)}.")
    if unrecorded:
        out.append(f"- Not recorded: {', '.join(unrecorded)}.")
    return [*out, ""]
