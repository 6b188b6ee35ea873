"""The README's recipes, run here: the GPU recipe's config (it composes, validates, keeps every paper
hyperparameter, and trains at toy size on the CPU), and μ/σ served by the MLflow UI of that run.

The grid on Slurm and Table 2 from the runs are run by the cluster smoke and the repro smoke in CI.
"""

from __future__ import annotations

import json
import math
import os
import socket
import subprocess
import sys
import time
import urllib.parse
import urllib.request
from pathlib import Path

import mlflow
import pytest

from shiftnorm.config.compose import compose_config
from shiftnorm.config.validate import validate
from tests.conftest import SMALL_PIXELS, TINY, seed_mlflow_store

BIN = Path(sys.executable).parent
GPU_RECIPE = ["agent=shiftnorm", "task=walker_walk", "seed=1", "preset=gpu"]
SHIFT_METRICS = ("aug/mu_x", "aug/mu_y", "aug/sigma_x", "aug/sigma_y", "aug/mu_drift", "aug/sigma_drift")


def _flat(node, prefix=""):
    out = {}
    for key, value in node.items():
        if isinstance(value, dict):
            out |= _flat(value, f"{prefix}{key}.")
        else:
            out[f"{prefix}{key}"] = value
    return out


def test_the_gpu_recipe_composes_validates_and_keeps_the_paper_s_settings():
    from omegaconf import OmegaConf

    with_preset = compose_config(GPU_RECIPE)
    validate(with_preset, on_this_machine=False)  # on a GPU box: the frames' check reads its GPU there
    plain = _flat(OmegaConf.to_container(compose_config(GPU_RECIPE[:-1]), resolve=True))
    fast = _flat(OmegaConf.to_container(with_preset, resolve=True))
    changed = {k for k in plain if plain[k] != fast[k]} - {"run_dir"}  # run_dir: the time of composing
    assert changed == {
        "trainer.accelerator",
        "trainer.precision",
        "perf.channels_last",
        "perf.compile",
        "perf.compile_mode",
        "perf.replay_frames",
        "perf.concurrent_eval",
    }
    assert (fast["trainer.accelerator"], fast["trainer.precision"]) == ("gpu", "bf16-mixed")
    assert (fast["perf.compile_mode"], fast["perf.replay_frames"]) == ("reduce-overhead", "device")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _get(url: str) -> dict:
    with urllib.request.urlopen(url, timeout=10) as r:
        return json.loads(r.read())


def _served_by_mlflow_ui(launch: Path, run_id: str, env: dict) -> dict[str, list[dict]]:
    """Each shift metric's history as `mlflow ui` on the run's store serves it to its charts."""
    port = _free_port()
    ui = subprocess.Popen(
        [
            str(BIN / "mlflow"),
            "ui",
            "--backend-store-uri",
            f"sqlite:///{launch}/mlflow.db",
            "--port",
            str(port),
        ],
        cwd=launch,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        base = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 120
        while True:
            try:
                if urllib.request.urlopen(f"{base}/health", timeout=2).status == 200:
                    break
            except OSError:
                pass
            assert ui.poll() is None and time.monotonic() < deadline, "mlflow ui did not start"
            time.sleep(0.5)
        served = {}
        for key in SHIFT_METRICS:
            query = urllib.parse.urlencode({"run_id": run_id, "metric_key": key})
            served[key] = _get(f"{base}/api/2.0/mlflow/metrics/get-history?{query}")["metrics"]
    finally:
        ui.terminate()
        ui.wait(timeout=30)
    return served


@pytest.mark.system
def test_the_gpu_recipe_trains_at_toy_size_and_the_ui_serves_its_shift(tmp_path):
    """The recipe's command with only the accelerator, the sizes and torch.compile changed, then recipe
    3's `mlflow ui` on its store: the UI's own REST API (what its charts read) serves μ and σ in pixels.

    perf.compile=false: the recipe's compile is CUDA graphs on a GPU (compile_mode reduce-overhead),
    which a CPU cannot run; on a CPU it would be plain inductor, whose update is checked against fp32
    eager in test_fast_modes.py, and it cost this test 50 of its 100 s alone (77 s against 27 s for
    the run itself, 2026-12-21)."""
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"} | {"MUJOCO_GL": "egl"}
    train = [
        str(BIN / "shiftnorm-train"),
        *GPU_RECIPE,
        "trainer.accelerator=cpu",
        *TINY,
        *SMALL_PIXELS,
        "task=cartpole_swingup",
        # 800 frames, no evaluation (this test reads the shift, not returns), logged every 50: 25
        # updates (one every 8 env steps, 3 in each 50-frame window) and 8 logged values of each shift
        # metric. The recipe's bf16 takes reference GEMMs on a CPU without native bf16: with 100 updates
        # and evaluations at 0 and 800 (each act a bf16 forward) this test took 161 s alone on an
        # AVX2-only EPYC (27 s for the run on AVX-512 BF16)
        "task.num_train_frames=800",
        "eval_every_frames=0",
        "log_every_frames=50",
        "agent.loop.update_every_steps=8",
        "perf.compile=false",
    ]
    seed_mlflow_store(tmp_path)
    done = subprocess.run(train, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    client = mlflow.MlflowClient(f"sqlite:///{tmp_path}/mlflow.db")
    [run] = client.search_runs([e.experiment_id for e in client.search_experiments()])
    assert run.info.status == "FINISHED"
    params = run.data.params
    assert params["trainer.precision"] == "bf16-mixed" and params["perf.channels_last"] == "True"

    served = _served_by_mlflow_ui(tmp_path, run.info.run_id, env)
    for key in SHIFT_METRICS:
        stored = client.get_metric_history(run.info.run_id, key)
        assert len(served[key]) == len(stored) >= 5, key  # one value every log_every_frames (50)
        assert [m["value"] for m in served[key]] == [m.value for m in stored], key
    # pixels: σ starts at sigma_init (2.582 px) and μ at 0, and each drift is the distance from there
    sigma0 = compose_config(["agent=shiftnorm"]).agent.model.sigma_init
    assert sigma0 == pytest.approx(2.582, abs=1e-3)
    assert served["aug/sigma_x"][0]["value"] == pytest.approx(sigma0, abs=0.05)
    assert served["aug/mu_x"][0]["value"] == pytest.approx(0.0, abs=0.05)
    for i in range(len(served["aug/mu_x"])):
        at = {k: served[k][i]["value"] for k in SHIFT_METRICS}
        assert at["aug/mu_drift"] == pytest.approx(math.hypot(at["aug/mu_x"], at["aug/mu_y"]), abs=1e-6)
        assert at["aug/sigma_drift"] == pytest.approx(
            math.hypot(at["aug/sigma_x"] - sigma0, at["aug/sigma_y"] - sigma0), abs=1e-6
        )
