"""The learning check's negative controls: broken builds that must fail it (``controls`` in
conf/learn_check.yaml; docs/learning-check.md).

A control is this code with one patch applied (``conf/learn_check_controls/*.patch``), in a copy of
the installed package made in the check's work folder and run by the check's own command with the
copy first on ``PYTHONPATH``. Everything else (task, budget, seeds, evaluation) is its agent's. A
control is judged against its agent's threshold: one that reaches it is a broken build the check
cannot tell from a healthy one, and the check fails. A control whose run fails (a NaN loss, say)
is caught. The patches are kept applying to the current code by tests/test_learning_check.py.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

import shiftnorm
from shiftnorm.config.compose import CONF_DIR

CONTROL_KEYS = ("agent", "patch", "breaks")


def control_run_name(name: str, task: str, seed: int) -> str:
    """A control's MLflow run name: never a learner's (``<agent>-<task>-s<seed>``)."""
    return f"control-{name}-{task}-s{seed}"


def check_controls(check: dict[str, Any], path: Path) -> None:
    """Refuse, in one line naming the key, a control without an agent that has a threshold, or without
    a patch file under the config folder; fill ``control_seeds`` (default: the learners' seeds)."""
    controls = check["controls"] = check.get("controls") or {}  # absent or null: no controls
    for name, spec in controls.items():
        missing = [k for k in CONTROL_KEYS if k not in (spec or {})]
        if missing:
            raise ValueError(
                f"{path}: controls.{name} has no {', '.join(missing)} (needs {', '.join(CONTROL_KEYS)})"
            )
        if spec["agent"] not in check["thresholds"]:
            allowed = ", ".join(check["thresholds"])
            raise ValueError(
                f"{path}: controls.{name}.agent={spec['agent']!r} has no threshold (allowed: {allowed})"
            )
        if not (CONF_DIR / spec["patch"]).is_file():
            raise ValueError(
                f"{path}: controls.{name}.patch={spec['patch']!r}: no such file under {CONF_DIR}"
            )
    seeds = check.setdefault("control_seeds", None)
    if seeds is None:
        check["control_seeds"] = list(check["seeds"])
    elif not (isinstance(seeds, list) and seeds and all(isinstance(s, int) for s in seeds)):
        raise ValueError(f"{path}: control_seeds={seeds!r} (allowed: null, or a list of integer seeds)")


def _no_enclosing_repo(folder: Path) -> dict[str, str]:
    """An environment in which git does not look above ``folder`` for a repository (the work folder
    may sit inside the project's own checkout, whose HEAD and diff are not the control's code)."""
    return {**os.environ, "GIT_CEILING_DIRECTORIES": str(folder.parent)}


def build_control_tree(name: str, spec: dict[str, Any], work: Path) -> Path:
    """``<work>/controls/<name>``, made afresh: the installed package (and the configs beside it) with
    the control's patch applied. Returns the folder to put first on ``PYTHONPATH``. ValueError, in
    one line, when the patch does not apply to this code."""
    root = work.resolve() / "controls" / name
    shutil.rmtree(root, ignore_errors=True)
    package = Path(shiftnorm.__file__).resolve().parent
    shutil.copytree(package, root / "src" / "shiftnorm", ignore=shutil.ignore_patterns("__pycache__"))
    if not (package / "_conf").is_dir():  # an editable install reads conf/ beside src/ (config/compose.py)
        shutil.copytree(CONF_DIR, root / "conf")
    patch = CONF_DIR / spec["patch"]
    applied = subprocess.run(
        ["git", "apply", str(patch)], cwd=root, env=_no_enclosing_repo(root), capture_output=True, text=True
    )
    if applied.returncode:
        why = (applied.stderr.strip().splitlines() or ["git apply failed"])[0]
        raise ValueError(f"controls.{name}: {spec['patch']} does not apply to this code ({why})")
    return root / "src"


def control_env(env: dict[str, str], name: str, tree: Path, commit: str) -> dict[str, str]:
    """The control run's environment: its copy first on PYTHONPATH, and the code it runs recorded as
    the project's commit plus the control's name (the copy is no git checkout)."""
    path = os.pathsep.join(p for p in (str(tree), env.get("PYTHONPATH", "")) if p)
    return {
        **env,
        "PYTHONPATH": path,
        "GIT_CEILING_DIRECTORIES": str(tree.parent.parent),
        "SHIFTNORM_GIT_COMMIT": f"{commit} + learning-check control {name}",
    }
