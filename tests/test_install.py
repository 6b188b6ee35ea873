"""A wheel and a non-editable install carry conf/: shiftnorm-train composes its configs without a source tree.

The fresh venv gets only the built wheel (``--no-deps``); its dependencies are lent from this
interpreter's site-packages through a ``.pth`` line, which adds that folder to ``sys.path`` without
running its ``.pth`` files, so this checkout's editable install stays out of the fresh venv.
"""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

pytestmark = pytest.mark.system  # pip installs into fresh virtual environments

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    build = tmp_path_factory.mktemp("build")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(out),
            str(ROOT),
        ],
        check=True,
        cwd=build,
        env={**os.environ, "PIP_DISABLE_PIP_VERSION_CHECK": "1"},
    )
    (path,) = out.glob("shiftnorm-*.whl")
    return path


def test_the_wheel_holds_every_config_file(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    configs = sorted(p.relative_to(ROOT / "conf").as_posix() for p in (ROOT / "conf").rglob("*.yaml"))
    assert configs and all(f"shiftnorm/_conf/{c}" in names for c in configs)
    assert "shiftnorm/report/data/paper_table2.csv" in names  # the report's reference data too


def test_a_non_editable_install_in_a_fresh_venv_composes_and_validates_configs(wheel: Path, tmp_path) -> None:
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "-q", str(wheel)],
        check=True,
        env={**os.environ, "PIP_DISABLE_PIP_VERSION_CHECK": "1"},
    )
    site = Path(
        subprocess.check_output(
            [python, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"], text=True
        ).strip()
    )
    (site / "lent_dependencies.pth").write_text(sysconfig.get_path("purelib") + "\n")
    elsewhere = tmp_path / "elsewhere"  # no conf/ here or above
    elsewhere.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "MLFLOW_TRACKING_URI")}

    where = subprocess.check_output(
        [python, "-c", "import shiftnorm.config.compose as c; print(c.__file__); print(c.CONF_DIR)"],
        cwd=elsewhere,
        env=env,
        text=True,
    ).split()
    assert where == [str(site / "shiftnorm" / "config" / "compose.py"), str(site / "shiftnorm" / "_conf")]

    job = subprocess.run(
        [venv / "bin" / "shiftnorm-train", "agent=shiftnorm", "task=walker_walk", "--cfg", "job"],
        cwd=elsewhere,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    assert job.returncode == 0, job.stderr
    assert "name: shiftnorm" in job.stdout and "name: walker_walk" in job.stdout
    assert not list(elsewhere.iterdir())  # printing the config writes nothing

    bad = subprocess.run(
        [venv / "bin" / "shiftnorm-train", "agent.replay.batch_size=0"],
        cwd=elsewhere,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    assert bad.returncode == 2 and "agent.replay.batch_size=0" in bad.stderr  # validated before anything runs
    assert not list(elsewhere.iterdir())
