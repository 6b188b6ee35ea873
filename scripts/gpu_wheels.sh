#!/usr/bin/env bash
# What scripts/gpu_check.sh carries to a GPU machine that has no network (run here, where PyPI and
# Debian's apt answer; about a minute):
#   .whl/  cp312 wheels of what the GPU image lacks (it has Python 3.12, torch, lightning, numpy,
#          scipy, pyyaml, requests, protobuf, absl-py, ...), pinned to the versions tested here;
#          dm_control repacked without locomotion/ and suite/dog_assets/ (85 + 21 MB that no paper task
#          loads) so that everything fits one call's 64 MiB;
#   .gl/   the EGL/GL loader packages that MuJoCo's EGL rendering needs there.
# Both folders are git-ignored; the device call names them in carry.
# Check the set here without a GPU: bash scripts/gpu_wheels.sh --verify (a Python 3.12 with only
# the image's packages that our code needs, the wheels on top: every import, a render, an MLflow run).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}

# The closure of dm-control, mujoco, mlflow-skinny (+ its SQLite store: sqlalchemy, alembic) and
# hydra-core, less what the image has (docs/benchmarks.md, "On a GPU"). Not taken: mlflow's server
# and UI (flask, gunicorn, the full mlflow wheel) and their dependencies; dvc, PyAV (the check
# records no videos) and the Slurm launcher.
WHEELS=(
    dm-control==1.0.53 dm-env==2.0 dm-tree==0.1.10 labmaze==1.0.6 glfw==2.11.1 pyopengl==4.0.0
    mujoco==4.1.0 mujoco-core==4.1.0
    hydra-core==1.3.8 omegaconf==2.3.1
    mlflow-skinny==3.18.0 sqlalchemy==2.1.10 alembic==1.20.1 mako==1.4.3 sqlparse==0.6.1
    cachetools==7.3.6 gitpython==3.2.1 gitdb==4.0.12 smmap==5.0.3 importlib-metadata==10.2.0
    opentelemetry-api==1.46.1 opentelemetry-sdk==1.46.1 opentelemetry-proto==1.46.1
    opentelemetry-semantic-conventions==0.67b1 pydantic==2.14.4 pydantic-core==2.50.5
    annotated-types==0.8.0 typing-inspection==0.4.5 python-dotenv==1.2.4 databricks-sdk==0.176.0
    google-auth==2.63.6 pyasn1==0.6.5 pyasn1-modules==0.4.2 lazy-importer==0.1.0
    fastapi==0.168.1 starlette==1.10.0 python-multipart==0.0.34 sniffio==1.3.1 orjson==3.13.0
    cryptography==50.0.2 cffi==2.1.1 pycparser==3.12 wcwidth==0.9.6
)
# hydra-core's pin has no wheel on PyPI, only a source archive: built here (pure Python).
SOURCE_ONLY=(antlr4-python3-runtime==4.9.3)
PLATFORMS=(--platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64
    --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 --platform manylinux1_x86_64)

fetch_wheels() {
    rm -rf .whl && mkdir -p .whl
    "$PY" -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
        "${PLATFORMS[@]}" -d .whl "${WHEELS[@]}"
    "$PY" -m pip wheel -q --no-deps -w .whl "${SOURCE_ONLY[@]}"
    slim_dm_control .whl/dm_control-*.whl
    du -sh .whl
}

# Rewrite the dm_control wheel without the folders no paper task loads (their RECORD lines too).
slim_dm_control() {
    "$PY" - "$1" <<'EOF'
import sys, zipfile
path = sys.argv[1]
drop = ("dm_control/locomotion/", "dm_control/suite/dog_assets/")
with zipfile.ZipFile(path) as src:
    items = [(i, src.read(i)) for i in src.infolist() if not i.filename.startswith(drop)]
with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as dst:
    for info, data in items:
        if info.filename.endswith(".dist-info/RECORD"):
            lines = data.decode().splitlines(keepends=True)
            data = "".join(line for line in lines if not line.startswith(drop)).encode()
        dst.writestr(info, data)
print(f"{path}: {len(items)} files kept")
EOF
}

fetch_gl() {
    rm -rf .gl && mkdir -p .gl /tmp/amd64/partial
    local o=(-oAPT::Architecture=amd64 -oAPT::Architectures=amd64 -oDir::State::Lists=/tmp/amd64)
    apt-get "${o[@]}" -qq update
    (cd .gl && apt-get "${o[@]}" -qq download libvulkan1 libegl1 libglvnd0 libopengl0 libgl1 libglx0 libgles2)
    du -sh .gl
}

# A Python 3.12 holding the image's packages that our code path imports (not torch: the check
# imports everything else and runs the env, Hydra and MLflow parts), the wheels installed on top
# exactly as gpu_check.sh installs them.
verify() {
    local py312=${PYTHON312:-}
    if [ -z "$py312" ]; then  # a pyenv shim may stand for a version it cannot run: the real binary first
        py312=$(ls "${PYENV_ROOT:-$HOME/.pyenv}"/versions/3.12*/bin/python3.12 2>/dev/null | head -1)
        py312=${py312:-$(command -v python3.12)}
    fi
    local venv=/tmp/gpu-wheels-verify
    rm -rf "$venv" /tmp/gpu-wheels-site
    "$py312" -m venv "$venv"
    # the image's packages that a traced training run imported, less torch and what only torch needs
    "$venv/bin/pip" install -q absl-py annotated-doc anyio attrs certifi charset-normalizer click \
        cloudpickle colorama cycler fonttools fsspec idna kiwisolver lxml markupsafe matplotlib numpy \
        packaging pandas pillow protobuf psutil pyarrow pygments pyparsing python-dateutil pyyaml \
        requests rich scipy setuptools six tabulate tqdm typing-extensions urllib3 zipp wrapt h11
    "$venv/bin/pip" install -q --no-index --no-deps --no-compile --upgrade --target /tmp/gpu-wheels-site .whl/*.whl
    PYTHONPATH=/tmp/gpu-wheels-site MUJOCO_GL=${MUJOCO_GL:-egl} "$venv/bin/python" - <<'EOF'
import tempfile, time
import hydra, omegaconf, mlflow, sqlalchemy, alembic, dm_control, mujoco
from dm_control import suite
tasks = [("cartpole", "swingup"), ("cheetah", "run"), ("finger", "spin"), ("hopper", "hop"),
         ("pendulum", "swingup"), ("quadruped", "walk"), ("reacher", "easy"), ("walker", "run"),
         ("walker", "walk")]
for domain, task in tasks:
    env = suite.load(domain, task, task_kwargs={"random": 1})
    env.reset()
    assert env.physics.render(84, 84, camera_id=2 if domain == "quadruped" else 0).shape == (84, 84, 3)
with tempfile.TemporaryDirectory() as d:
    client = mlflow.MlflowClient(f"sqlite:///{d}/mlflow.db")
    exp = client.create_experiment("verify")
    run = client.create_run(exp, run_name="verify-s1")
    client.log_metric(run.info.run_id, "eval/episode_reward", 1.5, step=10)
    client.set_terminated(run.info.run_id)
    assert client.get_metric_history(run.info.run_id, "eval/episode_reward")[0].value == 1.5
print(f"verified: 9 tasks rendered, an MLflow SQLite run, hydra {hydra.__version__}, "
      f"mujoco {mujoco.__version__}, mlflow {mlflow.__version__}")
EOF
}

case "${1:-}" in
    --verify) verify ;;
    "") fetch_wheels; fetch_gl; echo "ready: carry .whl and .gl; total $(du -shc .whl .gl | tail -1)" ;;
    *) echo "usage: $0 [--verify]" >&2; exit 2 ;;
esac
