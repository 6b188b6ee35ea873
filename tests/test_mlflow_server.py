"""A shared tracking server: a real `mlflow server` on 127.0.0.1 and two trainings logging to it at once."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import mlflow
import pytest

from .conftest import SMALL_PIXELS, TINY

pytestmark = pytest.mark.system  # an MLflow server and two trainings

BIN = Path(sys.executable).parent


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def server(tmp_path):
    port = _free_port()
    uri = f"http://127.0.0.1:{port}"
    log = (tmp_path / "server.log").open("w")
    proc = subprocess.Popen(
        [str(BIN / "mlflow"), "server", "--host", "127.0.0.1", "--port", str(port), "--workers", "1"]
        + ["--backend-store-uri", f"sqlite:///{tmp_path}/server.db"]
        + ["--artifacts-destination", str(tmp_path / "server-artifacts")],
        stdout=log,
        stderr=subprocess.STDOUT,
        env={k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"},
    )
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                with urllib.request.urlopen(f"{uri}/health", timeout=2) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(
                    f"mlflow server did not start:\n{(tmp_path / 'server.log').read_text()[-3000:]}"
                )
            time.sleep(0.5)
        yield uri, tmp_path
    finally:
        proc.terminate()
        proc.wait(timeout=30)
        log.close()


def test_two_concurrent_trainings_arrive_whole_on_one_server(server, tmp_path):
    uri, root = server
    launch = tmp_path / "launch"  # one launch dir, as on a cluster's shared file system
    launch.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    env.update(MUJOCO_GL="egl", OMP_NUM_THREADS="1")
    common = [
        str(BIN / "shiftnorm-train"),
        *TINY,
        *SMALL_PIXELS,
        "resume=never",
        "mlflow.experiment_name=shared",
        "eval_every_frames=1000",  # evaluations at frames 0 and 1000 (an evaluation is a 1000-frame episode)
    ]
    # one run names the server in its config, the other through the environment variable
    procs = [
        subprocess.Popen([*common, "seed=1", f"mlflow.tracking_uri={uri}"], cwd=launch, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True),
        subprocess.Popen([*common, "seed=2"], cwd=launch, env={**env, "MLFLOW_TRACKING_URI": uri},
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True),
    ]  # fmt: skip
    outputs = [p.communicate(timeout=900)[0] for p in procs]
    for p, out in zip(procs, outputs, strict=True):
        assert p.returncode == 0, out[-3000:]
    assert not (launch / "mlflow.db").exists()  # nothing went to the local default store

    client = mlflow.MlflowClient(uri)
    experiment = client.get_experiment_by_name("shared")
    runs = client.search_runs([experiment.experiment_id])
    assert sorted(r.info.run_name for r in runs) == ["drqv2-cartpole_swingup-s1", "drqv2-cartpole_swingup-s2"]
    keys = None
    for run in runs:
        assert run.info.status == "FINISHED"
        assert run.data.params["seed"] == run.data.tags["seed"]
        evals = client.get_metric_history(run.info.run_id, "eval/episode_reward")
        assert [m.step for m in evals] == [0, 1000]
        losses = client.get_metric_history(run.info.run_id, "train/critic_loss")
        # the first update after the 400 seed frames, then every log_every_frames (100) to the end
        steps = [m.step for m in losses]
        assert 400 <= steps[0] < 500 and steps[1:] == list(range(500, 1001, 100))
        run_keys = set(run.data.metrics)
        assert keys is None or run_keys == keys
        keys = run_keys
        artifacts = {a.path for a in client.list_artifacts(run.info.run_id)}
        assert {"config.yaml", "checkpoints"} <= artifacts
    assert len(list((root / "server-artifacts").rglob("final.ckpt"))) == 2  # proxied to the server's store
