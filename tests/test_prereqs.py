"""``scripts/check_prereqs.sh``: what a fresh machine lacks is named, with the apt line, before pip or
training fails deep inside (``make install`` and ``make train`` run it first)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "check_prereqs.sh"
APT_LINE = (
    "sudo apt-get install -y python3 python3-venv python3-dev libegl1 libgl1-mesa-dri libopengl0 g++ make git"
)


def _run(tmp_path: Path, **env: str) -> subprocess.CompletedProcess:
    full = {k: v for k, v in os.environ.items() if k != "SHIFTNORM_SKIP_PREREQS"} | env
    return subprocess.run(["bash", str(SCRIPT)], env=full, capture_output=True, text=True, timeout=60)


def _fake(tmp_path: Path, name: str, body: str) -> Path:
    path = tmp_path / name
    path.write_text("#!/usr/bin/env bash\n" + body + "\n")
    path.chmod(0o755)
    return path


def test_this_machine_has_them(tmp_path):
    done = _run(tmp_path, PYTHON=sys.executable)
    assert (done.returncode, done.stdout, done.stderr) == (0, "", "")


def test_missing_libraries_are_named_with_the_apt_line(tmp_path):
    empty_cache = _fake(tmp_path, "ldconfig", "exit 0")  # a library cache with nothing in it
    done = _run(tmp_path, PYTHON=sys.executable, LDCONFIG=str(empty_cache))
    assert done.returncode == 2
    first, second, _ = done.stderr.splitlines()
    assert first.startswith("shiftnorm: missing system prerequisites: libEGL.so.1 (libegl1); ")
    assert "libOpenGL.so.0 (libopengl0)" in first and "libEGL_mesa.so.0 (libegl-mesa0)" in first
    assert second == f"shiftnorm: on Debian/Ubuntu install them with: {APT_LINE}"
    no_compiler = _run(tmp_path, PYTHON=sys.executable, CXX=str(tmp_path / "no-such-g++"))
    assert (
        no_compiler.returncode == 2
        and "a C++ compiler for torch.compile on the CPU (g++)" in no_compiler.stderr
    )
    assert _run(tmp_path, LDCONFIG=str(empty_cache), SHIFTNORM_SKIP_PREREQS="1").returncode == 0


def test_a_python_without_venv_or_too_old_is_named(tmp_path):
    no_venv = _fake(
        tmp_path, "py-no-venv", f'[[ "$*" == *ensurepip* ]] && exit 1; exec {sys.executable} "$@"'
    )
    done = _run(tmp_path, PYTHON=str(no_venv))
    assert done.returncode == 2 and "Python's venv with pip (python3-venv)" in done.stderr
    old = _fake(tmp_path, "py-old", '[[ "$*" == *version_info* ]] && exit 1; echo 3.9.2')
    done = _run(tmp_path, PYTHON=str(old))
    assert done.returncode == 2 and "Python >= 3.10" in done.stderr and "is 3.9.2" in done.stderr
    done = _run(tmp_path, PYTHON=str(tmp_path / "nope"))
    assert done.returncode == 2 and "nope (Python >= 3.10)" in done.stderr


@pytest.mark.system
def test_make_train_stops_at_the_check_with_the_apt_line(tmp_path):
    """Before anything trains or is written (the venv is already installed here)."""
    empty_cache = _fake(tmp_path, "ldconfig", "exit 0")
    env = {k: v for k, v in os.environ.items() if k != "SHIFTNORM_SKIP_PREREQS"} | {
        "LDCONFIG": str(empty_cache)
    }
    before = set(ROOT.iterdir())
    done = subprocess.run(
        ["make", "-s", "train", "ARGS=--cfg job"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode != 0 and APT_LINE in done.stderr, done.stderr
    assert "agent:" not in done.stdout  # shiftnorm-train never ran
    assert set(ROOT.iterdir()) == before
