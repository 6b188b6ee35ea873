"""Static checks of the Docker files (no Docker needed): what scripts/docker_smoke.sh and its steps in
scripts/docker/ rely on."""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCKERFILE = (ROOT / "Dockerfile").read_text()
ENTRYPOINT = ROOT / "docker" / "entrypoint.sh"


def instructions(name: str) -> list[str]:
    return re.findall(rf"^{name}\s+(.*)$", DOCKERFILE, flags=re.MULTILINE)


def test_no_syntax_directive():
    # A "# syntax=" line makes BuildKit pull its frontend from a registry; builds here have none.
    assert not re.search(r"^#\s*syntax\s*=", DOCKERFILE, flags=re.MULTILINE | re.IGNORECASE)


def test_build_args():
    args = {a.split("=")[0] for a in instructions("ARG")}
    for name in ["VARIANT", "CPU_BASE_IMAGE", "CUDA_BASE_IMAGE", "TORCH_INDEX_URL", "APP_UID", "APP_GID"]:
        assert name in args
    assert "ARG VARIANT=cpu" in DOCKERFILE  # the CPU image by default
    assert "FROM base-${VARIANT}" in DOCKERFILE
    assert "ARG CPU_BASE_IMAGE=debian:bookworm-slim" in DOCKERFILE


def test_cuda_stage_enables_graphics():
    cuda = DOCKERFILE.split("AS base-cuda", 1)[1].split("FROM base-", 1)[0]
    assert re.search(r"NVIDIA_DRIVER_CAPABILITIES=\S*graphics", cuda)
    assert "libEGL_nvidia.so.0" in cuda


def test_runtime_settings():
    assert instructions("USER") == ["${APP_UID}:${APP_GID}"]  # numeric, non-root
    assert instructions("WORKDIR")[-1] == "/work/data"
    assert instructions("VOLUME") == ['["/work/data"]']
    assert "MUJOCO_GL=egl" in DOCKERFILE
    for pkg in ["libegl1", "libgl1-mesa-dri", "libopengl0"]:  # the smallest set that renders on Mesa
        assert pkg in DOCKERFILE
    assert instructions("ENTRYPOINT") == ['["tini", "--", "shiftnorm-entrypoint"]']
    assert instructions("CMD") == ['["shiftnorm-train", "--help"]']


def test_regular_install_ships_conf_inside_the_package():
    # setup.py copies conf/ into the wheel as shiftnorm/_conf: no source tree is needed at run time
    pip_lines = [
        line
        for line in DOCKERFILE.splitlines()
        if "pip-install.sh" in line and line.strip().startswith("sh ")
    ]
    assert pip_lines and all(" -e " not in line for line in pip_lines)
    assert "--no-deps /tmp/shiftnorm" in DOCKERFILE
    assert "COPY pyproject.toml setup.py MANIFEST.in README.md /tmp/shiftnorm/" in DOCKERFILE
    assert "rm -rf /tmp/shiftnorm" in DOCKERFILE  # the sources leave the image
    # the help composes the config, so it proves the packaged conf/ is found from outside a source tree
    assert "cd / \\\n && shiftnorm-train --help" in DOCKERFILE


def test_build_context_has_what_the_dockerfile_uses():
    ignore = (ROOT / ".dockerignore").read_text().split()
    for path in ["pyproject.toml", "setup.py", "MANIFEST.in", "README.md", "conf/", "src/", "docker/"]:
        assert f"!{path}" in ignore
    for source in re.findall(r"source=([\w./-]+)", DOCKERFILE):
        assert (ROOT / source).exists(), source
    # the smoke build copies a context folder: it must hold every top-level path the Dockerfile reads
    (copied,) = re.findall(r"^for f in (.+); do$", (ROOT / "scripts/docker/build_image.sh").read_text(), re.M)
    sources = re.findall(r"source=([\w./-]+)", DOCKERFILE)
    for line in instructions("COPY"):
        for source in line.split()[:-1]:
            assert (ROOT / source).exists(), source
            sources.append(source)
    for source in sources:
        assert source.split("/")[0] in copied.split(), source


def run_entrypoint(tmp_path: Path, *args: str) -> str:
    fake = tmp_path / "shiftnorm-train"
    fake.write_text('#!/bin/sh\necho "shiftnorm-train $*"\n')
    fake.chmod(0o755)
    env = {**os.environ, "PATH": f"{tmp_path}{os.pathsep}{os.environ['PATH']}"}
    out = subprocess.run(["sh", str(ENTRYPOINT), *args], env=env, capture_output=True, text=True, check=True)
    return out.stdout.strip()


def test_entrypoint_dispatch(tmp_path):
    assert run_entrypoint(tmp_path, "shiftnorm-train", "agent=drqv2") == "shiftnorm-train agent=drqv2"
    overrides = ("agent=drqv2", "preset=quick")
    assert run_entrypoint(tmp_path, *overrides) == "shiftnorm-train agent=drqv2 preset=quick"
    assert run_entrypoint(tmp_path, "--cfg", "job") == "shiftnorm-train --cfg job"
    assert run_entrypoint(tmp_path, "-m", "seed=1,2") == "shiftnorm-train -m seed=1,2"
    assert run_entrypoint(tmp_path, "+extra=1") == "shiftnorm-train +extra=1"
    assert run_entrypoint(tmp_path, "echo", "hello") == "hello"


SCRIPTS = ROOT / "scripts"
STEPS = sorted((SCRIPTS / "docker").glob("*.sh"))


def test_smoke_scripts_parse_and_are_strict():
    assert STEPS, "no scripts in scripts/docker/"
    orchestrators = ["docker_smoke.sh", "docker_gpu_build.sh", "fresh_machine_check.sh"]
    for script in [*(SCRIPTS / name for name in orchestrators), *STEPS]:
        subprocess.run(["bash", "-n", str(script)], check=True)
        lines = script.read_text().splitlines()
        assert lines[1].startswith("# ") or lines[0].startswith("# "), f"{script.name}: no header comment"
        assert "set -euo pipefail" in lines, f"{script.name}: no set -euo pipefail"


def test_smoke_orchestrator_runs_every_step():
    # docker_smoke.sh is the short orchestrator CI calls; each step is its own script (lib.sh is
    # sourced by all of them, stop_dockerd.sh runs from the EXIT trap). The CUDA image's checks are
    # run by its own orchestrator, docker_gpu_build.sh (make docker-gpu-build).
    text = (SCRIPTS / "docker_smoke.sh").read_text()
    gpu = (SCRIPTS / "docker_gpu_build.sh").read_text()
    for step in STEPS:
        runner = gpu if step.name == "check_gpu_image.sh" else text
        assert step.name in runner, f"no orchestrator runs {step.name}"
        if step.name != "lib.sh":
            assert os.access(step, os.X_OK), f"{step.name} is not executable"
    assert "trap cleanup EXIT" in text and "stop_dockerd.sh" in text.split("cleanup() {", 1)[1]
    assert "SKIP=77" in (SCRIPTS / "docker" / "lib.sh").read_text()  # the skipped exit status


def test_smoke_host_checks_use_the_mlflow_client():
    # The host-side checks are a pytest file run by the orchestrator, through MlflowClient (no SQL
    # on MLflow's tables); `make test` collects it and skips it.
    text = (SCRIPTS / "docker_smoke.sh").read_text()
    assert "-m pytest -m docker" in text and "tests/test_docker_smoke_outputs.py" in text
    checks = (ROOT / "tests" / "test_docker_smoke_outputs.py").read_text()
    assert "MlflowClient" in checks and "pytest.mark.docker" in checks
    assert "eval/episode_reward" in checks and "FINISHED" in checks and "git_commit" in checks
    orchestrators = ["docker_smoke.sh", "docker_gpu_build.sh", "fresh_machine_check.sh"]
    for script in [*(SCRIPTS / name for name in orchestrators), *STEPS]:
        assert "sqlite3" not in script.read_text(), script.name
    assert "docker:" in (ROOT / "pyproject.toml").read_text()  # the marker is registered
