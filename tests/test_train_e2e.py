"""A tiny real run end to end: dm_control, the stream, DrQ-v2, a real MLflow SQLite store."""

from pathlib import Path

import mlflow
import numpy as np
import pytest
import torch

from shiftnorm.agents.drqv2 import DrQV2
from shiftnorm.agents.shiftnorm import ShiftNorm
from shiftnorm.train import train

from .conftest import SMALL_PIXELS, TINY, compose_config, seed_mlflow_store

pytestmark = pytest.mark.system  # real tiny training runs


@pytest.fixture(scope="module")
def finished_run(finished_tiny_run):
    cfg, outcome, launch = finished_tiny_run
    return cfg, outcome.agent, outcome.run_id, launch


def _client(launch: Path) -> mlflow.MlflowClient:
    return mlflow.MlflowClient(f"sqlite:///{launch}/mlflow.db")


def test_run_is_tracked_in_sqlite_store_with_frame_steps(finished_run):
    cfg, _, run_id, launch = finished_run
    assert (launch / "mlflow.db").exists()
    client = _client(launch)
    run = client.get_run(run_id)
    assert run.info.status == "FINISHED"
    assert run.info.run_name == "drqv2-cartpole_swingup-s1"
    assert run.data.tags["agent"] == "drqv2" and run.data.tags["task"] == "cartpole_swingup"
    assert run.data.tags["seed"] == "1" and "git_commit" in run.data.tags
    assert run.data.params["agent.model.lr"] == "0.0001"
    assert run.data.params["task.action_repeat"] == "2"

    evals = client.get_metric_history(run_id, "eval/episode_reward")
    assert [m.step for m in evals] == [0, 1000]  # env frames, not batches
    losses = client.get_metric_history(run_id, "train/critic_loss")
    steps = [m.step for m in losses]
    assert steps[0] >= cfg.agent.loop.num_seed_frames and steps[-1] == 1000
    assert all(s % cfg.task.action_repeat == 0 for s in steps)
    for key in ["train/actor_loss", "train/critic_q", "train/batch_reward", "train/stddev", "perf/fps"]:
        assert client.get_metric_history(run_id, key), key
    episodes = client.get_metric_history(run_id, "train/episode_reward")
    assert [m.step for m in episodes] == [1000]
    assert all(np.isfinite(m.value) for m in losses)


def test_the_run_records_the_environment_that_produced_it(finished_run):
    """Versions, CPU, GPU and code as env.* tags and environment/<time>.json (runtime/environment.py),
    checked against what this process itself sees."""
    import hashlib
    import importlib.metadata
    import json
    import platform

    _, _, run_id, launch = finished_run
    client = _client(launch)
    tags = client.get_run(run_id).data.tags
    assert tags["env.python"] == platform.python_version()
    for package in ("torch", "mujoco", "dm-control", "numpy", "lightning"):
        assert tags[f"env.{package}"] == importlib.metadata.version(package), package
    flags = set(Path("/proc/cpuinfo").read_text().split("flags")[1].split("\n")[0].split())
    assert ("avx2" in tags["env.cpu_flags"].split(",")) == ("avx2" in flags)
    assert tags["env.gpu"] == ("none" if not torch.cuda.is_available() else torch.cuda.get_device_name(0))
    assert tags["env.git_dirty"] in ("true", "false") and tags["env.git_commit"] == tags["git_commit"]
    lock = Path(__file__).resolve().parents[1] / "requirements" / "cpu-dev.txt"
    assert tags["env.lock_sha256"] == hashlib.sha256(lock.read_bytes()).hexdigest()[:16]
    artifact = next(a for a in client.list_artifacts(run_id, "environment") if a.path.endswith(".json"))
    local = Path(client.download_artifacts(run_id, artifact.path, str(launch / "env-download")))
    recorded = json.loads(local.read_text())
    assert {f"env.{k}": str(v) for k, v in recorded.items()}.items() <= tags.items()


def test_config_and_checkpoint_are_artifacts(finished_run):
    _, _, run_id, launch = finished_run
    client = _client(launch)
    top = {a.path for a in client.list_artifacts(run_id)}
    assert {"config.yaml", "checkpoints"} <= top
    assert [a.path for a in client.list_artifacts(run_id, "checkpoints")] == ["checkpoints/final.ckpt"]
    local = Path(client.download_artifacts(run_id, "config.yaml", str(launch)))
    assert "num_train_frames: 1000" in local.read_text()


def test_checkpoint_round_trip(finished_run):
    _, agent, _, launch = finished_run
    ckpt = launch / "checkpoints" / "drqv2-cartpole_swingup-s1" / finished_run[2] / "final.ckpt"
    loaded = DrQV2.load_from_checkpoint(ckpt, map_location="cpu", weights_only=False)
    for (name, a), (_, b) in zip(agent.state_dict().items(), loaded.state_dict().items(), strict=True):
        torch.testing.assert_close(a.cpu(), b, msg=name)
    size = finished_run[0].env.image_size
    obs = np.random.default_rng(0).integers(0, 256, (9, size, size), dtype=np.uint8)
    np.testing.assert_array_equal(agent.act(obs, 10**6, True), loaded.act(obs, 10**6, True))
    opt_states = torch.load(ckpt, map_location="cpu", weights_only=False)["optimizer_states"]
    assert len(opt_states) == 3  # encoder, critic, actor


def test_shiftnorm_run_logs_mu_sigma_series_that_move(in_tmp):
    """Every update logged (log_every_frames = the 4 frames between updates), so consecutive values
    are one optimizer step apart. The default shift optimizer is SGD (Algorithm 2 lines 24-25): mu
    moves by exactly aug_lr times its gradient, ||mu_t - mu_t-1|| = aug_lr * ||dJ/dmu_t|| (Adam
    would move it by ~aug_lr whatever the gradient). sigma = softplus(rho) steps on rho, so
    |sigma_t - sigma_t-1| <= aug_lr * ||dJ/dsigma_t|| (sigmoid(rho)^2 <= 1), up to float32 rounding."""
    cfg = compose_config(
        ["agent=shiftnorm", *TINY, *SMALL_PIXELS, "eval_every_frames=0", "log_every_frames=4"]
    )
    assert cfg.agent.model.aug_optimizer == "sgd"
    seed_mlflow_store(in_tmp)
    outcome = train(cfg, in_tmp / "runs" / "sn", in_tmp)
    agent, run_id = outcome.agent, outcome.run_id
    client = _client(in_tmp)
    run = client.get_run(run_id)
    assert run.info.status == "FINISHED" and run.info.run_name == "shiftnorm-cartpole_swingup-s1"
    aug_lr = cfg.agent.model.aug_lr

    def series(key: str) -> np.ndarray:
        history = sorted(client.get_metric_history(run_id, key), key=lambda m: m.step)
        return np.array([[m.step, m.value] for m in history])

    mu_x, mu_y, sigma_x, sigma_y = (series(f"aug/{k}") for k in ("mu_x", "mu_y", "sigma_x", "sigma_y"))
    grad_mu, grad_sigma = series("aug/grad_norm_mu"), series("aug/grad_norm_sigma")
    steps = mu_x[:, 0]
    assert steps[-1] == 1000 and len(steps) == (1000 - 400) // 4  # one value per update
    for s in (mu_y, sigma_x, sigma_y, grad_mu, grad_sigma):
        np.testing.assert_array_equal(s[:, 0], steps)
    step_mu = np.hypot(np.diff(mu_x[:, 1]), np.diff(mu_y[:, 1]))
    np.testing.assert_allclose(step_mu, aug_lr * grad_mu[1:, 1], rtol=1e-3, atol=1e-12)
    ulp = np.spacing(np.float32(sigma_x[:, 1].max()))
    for s in (sigma_x, sigma_y):
        assert np.all(np.abs(np.diff(s[:, 1])) <= aug_lr * grad_sigma[1:, 1] + 2 * ulp)
    for s in (mu_x, mu_y, sigma_x, sigma_y):
        assert np.ptp(s[:, 1]) > 0, "never moved"
    sigma = client.get_metric_history(run_id, "aug/sigma_x")[0].value
    assert sigma == pytest.approx(cfg.agent.model.sigma_init, abs=1e-3)
    for key in [
        "train/loss_critic_eq7",
        "train/loss_similarity_eq8",
        "train/loss_batchstats_eq9",
        "train/loss_total_eq10",
        "aug/grad_norm_mu",
        "aug/grad_norm_sigma",
    ]:
        history = client.get_metric_history(run_id, key)
        assert history and all(np.isfinite(m.value) for m in history), key
    assert isinstance(agent, ShiftNorm)
