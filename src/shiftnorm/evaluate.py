"""``shiftnorm-eval``: evaluate a saved agent, log the returns (and a video) to a new MLflow run.

    shiftnorm-eval checkpoint=<folder or .ckpt> [episodes=10] [seed=S] [video=true] [task.name=...]
    shiftnorm-eval run_id=<training run id> ...           # its checkpoints/final.ckpt artifact
    shiftnorm-eval checkpoint=... last_eval=true          # the run's last evaluation, again

The agent, its networks and its env settings come from the checkpoint's config; only ``task.*`` may
be changed, to a task with the same action and observation shapes. Episodes are deterministic, with
the acting rule of training's evaluations (``shiftnorm.data.eval_episodes.run_episodes``). By default the
checkpoint's weights act on fresh episodes of the eval env seeded ``seed + EVAL_SEED_OFFSET`` (the
training seed's eval env starts there too). ``last_eval=true`` instead takes the weights and the eval
env's RandomState of the training run's last evaluation, both kept in every checkpoint: with as many
episodes, it reproduces that evaluation's return. Exit 0, or 2 on bad input with one line.
"""

from __future__ import annotations

import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import OmegaConf

from shiftnorm.config.keys import POSITIVE_INT, Allowed, defaults, setting
from shiftnorm.config.validate import check_mapping
from shiftnorm.data.eval_episodes import run_episodes
from shiftnorm.runtime.checkpoints import checkpoints_in, load_checkpoint_meta
from shiftnorm.runtime.tracking import check_tracking_server, ensure_experiment, resolve_tracking_uri
from shiftnorm.runtime.videos import VIDEO_DIR, encode_mp4, video_name

FINAL_ARTIFACT = "checkpoints/final.ckpt"  # what shiftnorm-train logs when a run finishes
TASK_KEYS_ALLOWED = ("name", "camera_id")  # task.* a user may change; the rest define the training


@dataclass(kw_only=True)
class EvalTask:
    name: str | None = None
    camera_id: int | None = setting(None, Allowed(lambda v: v is None or v >= 0, "null or an integer >= 0"))


@dataclass(kw_only=True)
class EvalMlflow:
    tracking_uri: str | None = None  # null: $MLFLOW_TRACKING_URI, else sqlite:///<cwd>/mlflow.db
    experiment_name: str | None = None  # null: the training run's experiment name


@dataclass(kw_only=True)
class EvalConfig:
    checkpoint: str | None = None  # a .ckpt file, or a run's checkpoint folder (final.ckpt, else the newest)
    run_id: str | None = None  # or: the final.ckpt artifact of this MLflow training run
    episodes: int = setting(10, POSITIVE_INT)
    seed: int | None = setting(None, Allowed(lambda v: v is None or v >= 0, "null or an integer >= 0"))
    last_eval: bool = False
    video: bool = True
    video_render_size: int | None = setting(None, Allowed(lambda v: v is None or v >= 16, "null or >= 16"))
    agent: str | None = None  # if given, the checkpoint's agent must be this one
    task: EvalTask = setting(EvalTask)
    mlflow: EvalMlflow = setting(EvalMlflow)
    out_dir: str = "eval-runs"  # where videos are written before they are logged


class EvalInputError(ValueError):
    """Bad input: one line, exit 2."""


def parse(argv: list[str]) -> EvalConfig:
    bad = [a for a in argv if "=" not in a]
    if bad:
        raise EvalInputError(f"{bad[0]!r}: arguments are key=value (e.g. checkpoint=path episodes=10)")
    try:
        given = OmegaConf.to_container(OmegaConf.from_dotlist(argv), resolve=True)
    except Exception as exc:  # OmegaConf's grammar errors
        raise EvalInputError(f"could not parse the arguments: {exc}") from None
    merged = OmegaConf.to_container(OmegaConf.merge(defaults(EvalConfig), given))
    errors: list[str] = []
    check_mapping(merged, EvalConfig, "", errors)
    if errors:
        raise EvalInputError(errors[0])
    if (given.get("checkpoint") is None) == (given.get("run_id") is None):
        raise EvalInputError("give exactly one of checkpoint=<folder or .ckpt> and run_id=<MLflow run id>")
    task = EvalTask(**merged.pop("task"))
    mlflow = EvalMlflow(**merged.pop("mlflow"))
    return EvalConfig(**merged, task=task, mlflow=mlflow)


def checkpoint_file(args: EvalConfig, uri: str, work: Path) -> Path:
    if args.run_id is not None:
        from mlflow.artifacts import download_artifacts
        from mlflow.exceptions import MlflowException

        try:
            local = download_artifacts(
                run_id=args.run_id, artifact_path=FINAL_ARTIFACT, tracking_uri=uri, dst_path=str(work)
            )
        except (MlflowException, OSError) as exc:
            reason = str(exc).splitlines()[0] if str(exc) else exc.__class__.__name__
            raise EvalInputError(
                f"run_id={args.run_id}: no {FINAL_ARTIFACT} artifact in {uri} ({reason})"
            ) from None
        return Path(local)
    path = Path(args.checkpoint)
    if path.is_dir():
        if (path / "final.ckpt").is_file():
            return path / "final.ckpt"
        ckpts = checkpoints_in(path)
        if not ckpts:
            raise EvalInputError(f"checkpoint={path}: no final.ckpt or frame-*.ckpt in that folder")
        return ckpts[-1][1]
    if not path.is_file():
        raise EvalInputError(f"checkpoint={path}: no such checkpoint file or folder")
    return path


def unflatten(flat: dict[str, Any]) -> dict[str, Any]:
    nested: dict[str, Any] = {}
    for key, value in flat.items():
        *parents, leaf = key.split(".")
        node = nested
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return nested


@dataclass
class Loaded:
    cfg: Any  # the training run's config (DictConfig), task.* overrides applied
    trained_cfg: Any  # the training run's config as it was
    run_id: str  # the training run
    frames: int  # env frames the weights were trained for
    state_dict: dict[str, torch.Tensor]
    env_random_state: tuple | None  # last_eval: the eval env's state when that evaluation began
    last_eval: dict | None


def load(path: Path, args: EvalConfig) -> Loaded:
    try:
        meta = load_checkpoint_meta(path, purpose="checkpoint")
    except ValueError as exc:
        raise EvalInputError(str(exc)) from None
    ckpt = torch.load(path, map_location="cpu", weights_only=False)
    trained_cfg = OmegaConf.create(unflatten(meta["config"]))
    cfg = trained_cfg.copy()
    if args.agent is not None and args.agent != cfg.agent.name:
        raise EvalInputError(f"agent={args.agent}: {path} holds a {cfg.agent.name} agent")
    for key in TASK_KEYS_ALLOWED:
        value = getattr(args.task, key)
        if value is not None:
            cfg.task[key] = value
    last_eval = ckpt.get("last_eval")
    if args.last_eval:
        if not last_eval:
            raise EvalInputError(f"last_eval=true: {path} has no evaluation recorded (none had run)")
        return Loaded(
            cfg,
            trained_cfg,
            meta["run_id"],
            last_eval["frame"],
            last_eval["state_dict"],
            last_eval["env_random_state"],
            last_eval,
        )
    frames = ckpt["online_agent"]["frames"]  # the frames the weights were trained for (final.ckpt too)
    return Loaded(cfg, trained_cfg, meta["run_id"], frames, ckpt["state_dict"], None, last_eval)


def build_agent(loaded: Loaded, env: Any, trained_env: Any) -> Any:
    import hydra

    if env.action_shape != trained_env.action_shape or env.observation_shape != trained_env.observation_shape:
        raise EvalInputError(
            f"task.name={loaded.cfg.task.name}: action shape {env.action_shape} and observation shape "
            f"{env.observation_shape}, but the agent was trained with {trained_env.action_shape} and "
            f"{trained_env.observation_shape}"
        )
    agent = hydra.utils.instantiate(
        loaded.cfg.agent.model, obs_shape=env.observation_shape, action_shape=env.action_shape
    )
    try:
        agent.load_state_dict(loaded.state_dict)
    except RuntimeError as exc:
        first = str(exc).splitlines()[1].strip() if "\n" in str(exc) else str(exc)
        name = loaded.cfg.agent.name
        raise EvalInputError(f"the checkpoint's weights do not fit a {name} agent: {first}") from None
    agent.eval()
    return agent


def evaluate(args: EvalConfig, launch_dir: Path) -> dict[str, Any]:
    """Load, run the episodes, log a new MLflow run; returns what was logged."""
    from shiftnorm.train import EVAL_SEED_OFFSET, make_env

    uri = resolve_tracking_uri(args.mlflow.tracking_uri, launch_dir)
    problem = check_tracking_server(uri)
    if problem:
        raise EvalInputError(problem)
    with tempfile.TemporaryDirectory() as work:
        loaded = load(checkpoint_file(args, uri, Path(work)), args)
    cfg = loaded.cfg
    seed = cfg.seed if args.seed is None else args.seed
    env = make_env(cfg, seed + EVAL_SEED_OFFSET)
    agent = build_agent(loaded, env, make_env(loaded.trained_cfg, seed))
    if loaded.env_random_state is not None:
        env.set_random_state(loaded.env_random_state)
    record = None
    if args.video:
        size = args.video_render_size
        record = (
            (lambda ts: ts.frame.transpose(1, 2, 0)) if size is None else (lambda _: env.render_view(size))
        )
    with torch.no_grad():
        done = run_episodes(env, agent.act, args.episodes, loaded.frames // cfg.task.action_repeat, record)
    result = {
        "mean": sum(done.returns) / len(done.returns),  # summed as training's evaluation sums them
        "std": float(np.std(done.returns)),
        "returns": done.returns,
        "frames": loaded.frames,
        "training_run_id": loaded.run_id,
        "seed": seed,
        "tracking_uri": uri,
    }
    video = None
    if done.video is not None:  # kept on disk (out_dir/eval-*/) as well as logged
        (launch_dir / args.out_dir).mkdir(parents=True, exist_ok=True)
        folder = Path(tempfile.mkdtemp(prefix="eval-", dir=launch_dir / args.out_dir))
        video = encode_mp4(done.video, folder / video_name(loaded.frames), round(env.steps_per_second))
    result["run_id"] = log_eval_run(args, cfg, result, video, launch_dir)
    return result


def log_eval_run(
    args: EvalConfig, cfg: Any, result: dict[str, Any], video: Path | None, launch_dir: Path
) -> str:
    """A new MLflow run, tagged with the training run it evaluates; returns its id."""
    from mlflow.tracking import MlflowClient

    uri = result["tracking_uri"]
    artifact_location = (launch_dir / "mlruns").resolve().as_uri() if uri.startswith("sqlite:") else None
    experiment_id = ensure_experiment(
        uri, args.mlflow.experiment_name or cfg.mlflow.experiment_name, artifact_location
    )
    client = MlflowClient(uri)
    tags = {
        "evaluated_run_id": result["training_run_id"],
        "agent": cfg.agent.name,
        "task": cfg.task.name,
        "seed": str(result["seed"]),
        "weights": "last_eval" if args.last_eval else "checkpoint",
        "run_kind": "eval",  # not a training run of the cell (shiftnorm.pipeline.run_selection)
        "mlflow.runName": f"eval-{cfg.agent.name}-{cfg.task.name}-s{result['seed']}",
    }
    run_id = client.create_run(experiment_id, tags=tags).info.run_id
    client.log_param(run_id, "episodes", args.episodes)
    client.log_param(run_id, "checkpoint_frames", result["frames"])
    for i, value in enumerate(result["returns"]):
        client.log_metric(run_id, "eval/episode_return", value, step=i)
    client.log_metric(run_id, "eval/episode_reward", result["mean"], step=result["frames"])
    client.log_metric(run_id, "eval/episode_reward_std", result["std"], step=result["frames"])
    if video is not None:
        client.log_artifact(run_id, str(video), artifact_path=VIDEO_DIR)
    client.set_terminated(run_id, "FINISHED")
    return run_id


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    try:
        args = parse(argv)
        result = evaluate(args, Path.cwd())
    except EvalInputError as exc:
        print(f"shiftnorm-eval: {exc}", file=sys.stderr)
        sys.exit(2)
    n = len(result["returns"])
    print(
        f"shiftnorm-eval: return {result['mean']:.1f} +- {result['std']:.1f} over {n} episodes "
        f"(weights of frame {result['frames']} of run {result['training_run_id']}); "
        f"MLflow run {result['run_id']} in {result['tracking_uri']}"
    )


if __name__ == "__main__":
    main()
