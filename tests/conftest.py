"""Shared fixtures: configs composed from conf/ exactly as shiftnorm-train composes them."""

from __future__ import annotations

import atexit
import functools
import shutil
import tempfile
from pathlib import Path

import mlflow
import pytest
from omegaconf import DictConfig

from shiftnorm.config.compose import compose_config  # the tests' modules import it from here

# Tiny sizes, real components: 84x84 pixels kept, small networks, batches and budgets.
# Cheap pixels: shadows, reflections and multisampling off cut a frame from 33 to 8 ms on Mesa's
# llvmpipe (rendering was most of a tiny run); the paper's full-effect pixels are tested in
# test_envs.py and by CI's pipeline and Docker smokes.
CHEAP_PIXELS = ["env.render.shadows=false", "env.render.reflections=false", "env.render.multisampling=false"]
TINY = [
    "agent.replay.batch_size=8",
    "agent.replay.capacity=5000",
    "agent.model.hidden_dim=32",
    "agent.model.feature_dim=16",
    "agent.model.num_expl_steps=100",
    "agent.loop.num_seed_frames=400",
    "task.num_train_frames=1000",
    "eval_every_frames=500",
    "num_eval_episodes=1",
    "log_every_frames=100",
    "checkpoint.every_frames=0",  # only on a stop (the default 100k frames would never trigger)
    *CHEAP_PIXELS,
]


# Cheaper still, for system tests whose subject is not the 84 px network (servers, resume, recipes):
# 48 px images halve a tiny DrQ-v2 run (its 84 px updates cost most of it).
SMALL_PIXELS = ["env.image_size=48", "env.render.skybox=false"]


@pytest.fixture
def tiny_cfg() -> DictConfig:
    return compose_config(TINY)


@pytest.fixture
def in_tmp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Run in a fresh directory with no tracking server configured."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    return tmp_path


@functools.cache
def _empty_store_template() -> Path:
    """An empty MLflow SQLite store, made once per test process in a folder of its own (MLflow names
    the Default experiment's artifact folder after the cwd), removed at exit."""
    folder = Path(tempfile.mkdtemp(prefix="mlflow-template-"))
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    mp = pytest.MonkeyPatch()
    mp.chdir(folder)
    try:
        mlflow.MlflowClient(f"sqlite:///{folder / 'mlflow.db'}").search_experiments()
    finally:
        mp.undo()
    return folder / "mlflow.db"


def seed_mlflow_store(launch: Path) -> None:
    """An empty MLflow SQLite store at ``launch/mlflow.db`` (unless one is there), copied from
    ``_empty_store_template``. A new store's schema is made by MLflow's migrations, 3 s alone, and most
    system tests start from a new store; the copy holds the schema and MLflow's Default experiment
    (whose artifact location names the template's folder; the runs log to their own experiment), and
    the run finds it as it would find a user's store. Making a store from nothing is test_store_race's
    subject, and the first run of test_resume's uninterrupted fixture, the MLflow-server pair, the
    pipeline cell and the GPU check's dry run each make theirs."""
    launch.mkdir(parents=True, exist_ok=True)
    if not (launch / "mlflow.db").exists():
        shutil.copyfile(_empty_store_template(), launch / "mlflow.db")


def tiny_run(launch: Path, overrides: list[str]):
    """One real tiny training run launched in ``launch``: (cfg, Outcome, MLflow client of its store)."""
    from shiftnorm.train import train

    seed_mlflow_store(launch)
    mp = pytest.MonkeyPatch()
    mp.chdir(launch)
    mp.delenv("MLFLOW_TRACKING_URI", raising=False)
    try:
        cfg = compose_config([*TINY, *overrides])
        outcome = train(cfg, launch / "runs" / "tiny", launch)
    finally:
        mp.undo()
    return cfg, outcome, mlflow.MlflowClient(f"sqlite:///{launch}/mlflow.db")


# The finished tiny DrQ-v2 run several modules read (test_train_e2e, test_eval_videos,
# test_concurrent_eval): evaluations at frames 0 and 1000, each recording a video at a larger render
# size than the env's pixels, which are 48 px (SMALL_PIXELS: the subject is the run's tracking,
# videos and evaluation, not the 84 px network, which test_drqv2, the SAC/DDPG runs and CI's smokes
# train). Those files run on one xdist worker (SharedRunScheduling), so that the run is made once
# per test session, not once per worker.
FINISHED_TINY = ["eval_every_frames=1000", "video.every_evals=1", "video.render_size=96", *SMALL_PIXELS]


@pytest.fixture(scope="session")
def finished_tiny_run(tmp_path_factory):
    """(cfg, Outcome, launch dir) of one real tiny run with FINISHED_TINY's overrides."""
    launch = tmp_path_factory.mktemp("launch")
    cfg, outcome, _ = tiny_run(launch, FINISHED_TINY)
    return cfg, outcome, launch


# The longest files first (measured with --durations on 2 cores), so that under `make test` (xdist,
# a file per worker) the last file to start is a short one; the rest keep pytest's order.
LONGEST_FIRST = [
    "test_readme_recipes.py",  # its one test compiles (~2 min with a cold inductor cache)
    "test_resume_matrix.py",
    "test_fast_modes.py",
    "test_resume.py",
    "test_eval_videos.py",
    "test_gpu_check.py",
    "test_train_e2e.py",
    "test_pipeline.py",
    "test_learning_check.py",
    "test_mlflow_server.py",
    "test_stream.py",
    "test_sac.py",
    "test_shiftnorm.py",
    "test_ddpg.py",
    "test_concurrent_eval.py",
    "test_progress.py",
    "test_bench.py",
    "test_failures.py",
]


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: in-file order kept


# Files that read one session fixture's run: xdist hands them to one worker as one unit of work.
SAME_WORKER = {
    name: "finished_tiny_run"
    for name in ("test_eval_videos.py", "test_train_e2e.py", "test_concurrent_eval.py")
}


# Files of long tests that share no module fixture: each test is a unit of work of its own, so that
# the two workers can run two of them at once instead of one worker running them all in a row.
EACH_TEST_ITS_OWN = {"test_resume_matrix.py"}


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config: pytest.Config, log):
    """`--dist loadfile` (make test), with the files of SAME_WORKER as one scope and the tests of
    EACH_TEST_ITS_OWN as a scope each."""
    if config.getoption("dist") != "loadfile":
        return None
    from xdist.scheduler import LoadFileScheduling

    class SharedRunScheduling(LoadFileScheduling):
        def _split_scope(self, nodeid: str) -> str:
            path = super()._split_scope(nodeid)
            if Path(path).name in EACH_TEST_ITS_OWN:
                return nodeid
            return SAME_WORKER.get(Path(path).name, path)

    return SharedRunScheduling(config, log)
