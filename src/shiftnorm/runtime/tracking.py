"""MLflow through Lightning's MLFlowLogger: store resolution, params, tags, artifacts."""

from __future__ import annotations

import fcntl
import os
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from omegaconf import DictConfig, OmegaConf

if TYPE_CHECKING:  # Lightning is imported where a logger is made: it costs a process ~5 s of
    # start-up, which the commands that only read or prepare a store (export, report, the
    # learning check's judge, a sweep's preflight) do not need
    from lightning.pytorch.loggers import MLFlowLogger


def resolve_tracking_uri(configured: str | None, launch_dir: Path) -> str:
    """$MLFLOW_TRACKING_URI wins, then the config, then an embedded SQLite store in the launch dir.

    Resolved here, not left to Lightning, which reads the variable once at import time.
    """
    return (
        os.environ.get("MLFLOW_TRACKING_URI") or configured or f"sqlite:///{launch_dir.resolve()}/mlflow.db"
    )


def git_commit(path: Path) -> str:
    """HEAD of the checkout, else $SHIFTNORM_GIT_COMMIT (set in the Docker image), else "unknown"."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=path, capture_output=True, text=True, timeout=10, check=True
        )
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return os.environ.get("SHIFTNORM_GIT_COMMIT", "unknown")


def flatten(cfg: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in cfg.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(flatten(value, f"{name}."))
        else:
            flat[name] = value
    return flat


def check_tracking_server(uri: str, timeout_s: float = 10.0) -> str | None:
    """None if the tracking store answers; else a one-line reason. Only remote stores are probed."""
    if not uri.startswith(("http://", "https://")):
        return None
    import urllib.error
    import urllib.request

    try:
        with urllib.request.urlopen(f"{uri.rstrip('/')}/health", timeout=timeout_s) as response:
            if response.status == 200:
                return None
            return f"MLflow tracking server {uri} answered {response.status} on /health"
    except (urllib.error.URLError, OSError) as exc:
        reason = getattr(exc, "reason", exc)
        hint = "set mlflow.tracking_uri or MLFLOW_TRACKING_URI"
        return f"MLflow tracking server {uri} is unreachable ({reason}); {hint}"


def ensure_experiment(uri: str, name: str, artifact_location: str | None) -> str:
    """The experiment's id, creating it if needed; safe when many runs start at once.

    Lightning's logger checks for the experiment and then creates it: two jobs of an array starting
    together against one server both see none, and the second fails with RESOURCE_ALREADY_EXISTS.
    """
    from mlflow.exceptions import MlflowException
    from mlflow.tracking import MlflowClient

    with sqlite_store_lock(uri):
        client = MlflowClient(uri)
        experiment = client.get_experiment_by_name(name)
        if experiment is not None:
            return experiment.experiment_id
        try:
            return client.create_experiment(name, artifact_location=artifact_location)
        except MlflowException as exc:
            if exc.error_code != "RESOURCE_ALREADY_EXISTS":
                raise
            return client.get_experiment_by_name(name).experiment_id  # another run created it first


@contextmanager
def sqlite_store_lock(uri: str) -> Iterator[None]:
    """For a SQLite store, an exclusive lock on ``<db>.lock`` while held; nothing for other stores.

    The first client of a new SQLite store creates its schema by running MLflow's migrations; several
    processes doing so at once (jobs of a sweep starting together) fail in alembic ("expected to match
    one row"). Under the lock the first one migrates and the others find the schema made.
    """
    if not uri.startswith("sqlite:///"):
        yield
        return
    db = Path(uri[len("sqlite:///") :])
    db.parent.mkdir(parents=True, exist_ok=True)
    with open(db.with_name(db.name + ".lock"), "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def newest_run(uri: str, run_name: str, experiment: str | None = None) -> Any:
    """The newest MLflow run named ``run_name`` in ``experiment`` (None: in any), or None."""
    from mlflow.tracking import MlflowClient

    client = MlflowClient(uri)
    if experiment is None:
        ids = [e.experiment_id for e in client.search_experiments()]
    else:
        found = client.get_experiment_by_name(experiment)
        ids = [found.experiment_id] if found is not None else []
    if not ids:
        return None
    runs = client.search_runs(
        ids,
        filter_string=f"tags.mlflow.runName = '{run_name}'",
        order_by=["attributes.start_time DESC"],
        max_results=1,
    )
    return runs[0] if runs else None


def make_logger(cfg: DictConfig, launch_dir: Path, run_id: str | None = None) -> MLFlowLogger:
    """A logger on a new run, or on the existing ``run_id`` when resuming."""
    from lightning.pytorch.loggers import MLFlowLogger

    uri = resolve_tracking_uri(cfg.mlflow.tracking_uri, launch_dir)
    artifact_location = cfg.mlflow.artifact_location
    if artifact_location is None and uri.startswith("sqlite:"):
        artifact_location = (launch_dir / "mlruns").resolve().as_uri()
    ensure_experiment(uri, cfg.mlflow.experiment_name, artifact_location)
    tags = {
        "agent": cfg.agent.name,
        "task": cfg.task.name,
        "seed": str(cfg.seed),
        "run_kind": "train",  # shiftnorm-eval's runs carry the same three tags: run_selection.py
        "git_commit": git_commit(Path(__file__).parent),
    }
    return MLFlowLogger(
        experiment_name=cfg.mlflow.experiment_name,
        run_name=cfg.run_name,
        tracking_uri=uri,
        tags=tags,
        artifact_location=artifact_location,
        run_id=run_id,
    )


def log_environment(logger: MLFlowLogger, run_dir: Path) -> dict[str, Any]:
    """This invocation's environment (runtime/environment.py) as ``env.*`` tags and an artifact, and
    its command-line overrides as given as the tag ``overrides`` (the params hold resolved values)."""
    import json
    import time

    from mlflow.entities import RunTag

    from shiftnorm.config.keys import command_line_overrides
    from shiftnorm.runtime.environment import describe

    env, diff = describe()
    tags = [RunTag(f"env.{k}", str(v)[:5000]) for k, v in env.items()]
    tags.append(RunTag("overrides", " ".join(command_line_overrides())[:5000]))
    logger.experiment.log_batch(logger.run_id, tags=tags)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    path = run_dir / f"environment-{stamp}.json"
    path.write_text(json.dumps(env, indent=2) + "\n")
    logger.experiment.log_artifact(logger.run_id, str(path), artifact_path="environment")
    if diff:
        patch = run_dir / f"environment-{stamp}.diff"
        patch.write_text(diff)
        logger.experiment.log_artifact(logger.run_id, str(patch), artifact_path="environment")
    return env


def log_config(logger: MLFlowLogger, cfg: DictConfig, run_dir: Path) -> None:
    """The whole resolved config as params (dotted keys) and the composed YAML as an artifact."""
    resolved = OmegaConf.to_container(cfg, resolve=True)
    logger.log_hyperparams(flatten(resolved))
    path = run_dir / "config.yaml"
    path.write_text(OmegaConf.to_yaml(cfg, resolve=True))
    logger.experiment.log_artifact(logger.run_id, str(path))
