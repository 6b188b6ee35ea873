"""Host-side checks of the Docker smoke run's outputs, through MLflow's client API.

scripts/docker_smoke.sh trains in a container with a host folder mounted at /work/data, then runs
``pytest -m docker`` on this file with SHIFTNORM_DOCKER_SMOKE_DIR naming that folder. Without it
(``make test``) every test here is skipped: they need the container run's outputs, not Docker itself.

Environment:
  SHIFTNORM_DOCKER_SMOKE_DIR     the host folder that was /work/data in the container (required)
  SHIFTNORM_DOCKER_SMOKE_UID     uid of the image's user (default: the owner of that folder, which
                                 the smoke script hands over to the container user)
  SHIFTNORM_DOCKER_SMOKE_COMMIT  the commit the image was built from (default: this checkout's HEAD)
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path, PurePosixPath

import pytest
from mlflow import MlflowClient
from mlflow.artifacts import list_artifacts
from mlflow.entities import Run, ViewType

ROOT = Path(__file__).resolve().parents[1]
DIR_ENV = "SHIFTNORM_DOCKER_SMOKE_DIR"
CONTAINER_DATA = "/work/data"  # the image's working directory and volume (Dockerfile)
EVAL_METRIC = "eval/episode_reward"

pytestmark = [
    pytest.mark.docker,
    pytest.mark.skipif(
        not os.environ.get(DIR_ENV),
        reason=f"{DIR_ENV} is not set: these check the outputs of scripts/docker_smoke.sh, which runs them",
    ),
]


@pytest.fixture(scope="module")
def data_dir() -> Path:
    return Path(os.environ[DIR_ENV])


@pytest.fixture(scope="module")
def store(data_dir: Path) -> Path:
    db = data_dir / "mlflow.db"
    found = sorted(p.name for p in data_dir.iterdir()) if data_dir.is_dir() else "no such folder"
    assert db.is_file(), f"no mlflow.db in the mounted folder {data_dir}: {found}"
    return db


@pytest.fixture(scope="module")
def client(store: Path) -> MlflowClient:
    return MlflowClient(tracking_uri=f"sqlite:///{store}")


@pytest.fixture(scope="module")
def run(client: MlflowClient) -> Run:
    # Every run in the store, deleted ones and those of any experiment included: the container
    # made exactly one.
    experiments = client.search_experiments(view_type=ViewType.ALL)
    runs = client.search_runs([e.experiment_id for e in experiments], run_view_type=ViewType.ALL)
    assert len(runs) == 1, f"expected one run, found {[(r.info.run_name, r.info.status) for r in runs]}"
    return runs[0]


def expected_commit() -> str:
    commit = os.environ.get("SHIFTNORM_DOCKER_SMOKE_COMMIT")
    if commit:
        return commit
    out = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True)
    return out.stdout.strip() or "unknown"


def test_store_belongs_to_the_container_user(data_dir: Path, store: Path):
    # The container wrote the store as the image's non-root user, not as root.
    uid = int(os.environ.get("SHIFTNORM_DOCKER_SMOKE_UID") or data_dir.stat().st_uid)
    assert uid != 0, f"the container user is root (uid of {data_dir})"
    owner = store.stat().st_uid
    assert owner == uid, f"mlflow.db belongs to uid {owner}, not to the container user {uid}"


def test_one_finished_run(run: Run):
    assert run.info.status == "FINISHED", f"run {run.info.run_name} ({run.info.run_id}) is {run.info.status}"


def test_eval_metric_logged(client: MlflowClient, run: Run):
    history = client.get_metric_history(run.info.run_id, EVAL_METRIC)
    evals = sorted((m.step, m.value) for m in history)
    assert evals, f"run {run.info.run_name} has no {EVAL_METRIC}"
    print(f"run {run.info.run_name} ({run.info.run_id}) {run.info.status}; {EVAL_METRIC} {evals}")


def test_git_commit_tag_is_the_built_commit(run: Run):
    # The image has no .git: the tag comes from the GIT_COMMIT build argument (SHIFTNORM_GIT_COMMIT).
    tag = run.data.tags.get("git_commit")
    commit = expected_commit()
    assert tag == commit, f"run {run.info.run_name}: git_commit tag {tag!r}, built from {commit!r}"


def test_artifacts_on_the_volume(data_dir: Path, run: Run):
    # The artifact store is under /work/data/mlruns in the container, i.e. on the mounted folder:
    # read it there (the run's own URI names the container's path).
    uri = run.info.artifact_uri
    prefix = f"file://{CONTAINER_DATA}/"
    assert uri.startswith(prefix), f"artifact URI {uri} is not on the volume {CONTAINER_DATA}"
    host = data_dir / uri.removeprefix(prefix)
    assert host.is_dir(), f"no artifact folder {host} on the host"
    # (list_artifacts names entries from the URI's parent folder: compare their last parts only)
    top = {PurePosixPath(a.path).name for a in list_artifacts(artifact_uri=host.as_uri())}
    ckpts = host / "checkpoints"
    checkpoints = {PurePosixPath(a.path).name for a in list_artifacts(artifact_uri=ckpts.as_uri())}
    assert "config.yaml" in top, f"no config.yaml among the run's artifacts {sorted(top)}"
    assert "final.ckpt" in checkpoints, f"no checkpoints/final.ckpt among {sorted(checkpoints)}"


def test_evaluation_video_is_encoded_in_the_image(data_dir: Path, run: Run):
    # The image's PyAV encoded the final evaluation's video; it decodes here to a whole episode.
    from shiftnorm.runtime.videos import decode_frames

    host = data_dir / run.info.artifact_uri.removeprefix(f"file://{CONTAINER_DATA}/") / "videos"
    videos = sorted(host.glob("step_*.mp4"))
    assert videos, f"no videos/step_*.mp4 among the run's artifacts in {host}"
    frames = decode_frames(videos[-1])
    assert frames.shape[0] > 1 and frames.shape[-1] == 3, f"{videos[-1]} decodes to {frames.shape}"


def test_the_image_has_exactly_the_locked_versions(run: Run):
    """The container's run recorded its libraries (env.* tags): those of requirements/cpu.txt."""
    import re

    lock = (ROOT / "requirements" / "cpu.txt").read_text()
    pins = dict(re.findall(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==(\S+)", lock, re.MULTILINE))
    for package in ("torch", "mujoco", "dm-control", "numpy", "lightning", "mlflow", "hydra-core"):
        assert run.data.tags[f"env.{package}"] == pins[package], package
