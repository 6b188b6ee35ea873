"""``shiftnorm-eval``: evaluate a saved agent, log the returns (and a video) to a new MLflow run.

    shiftnorm-eval checkpoint=<folder or .ckpt> [episodes=10] [seed=S] [video=true] [task=...]
    shiftnorm-eval run_id=<training run id> ...           # its checkpoints/final.ckpt artifact
    shiftnorm-eval checkpoint=... last_eval=true          # the run's last evaluation, again
    shiftnorm-eval --help                                 # every key, its default and what is allowed

Overrides are Hydra's, as ``shiftnorm-train``'s: Hydra's compose API reads them against the defaults
of ``EvalConfig`` (registered in Hydra's config store), then our validation checks types and ranges.
The agent, its networks and its env settings come from the checkpoint's config; only the task name
and camera may be changed, to a task with the same action and observation shapes. Episodes are
deterministic, with the acting rule of training's evaluations
(``shiftnorm.data.eval_episodes.run_episodes``). By default the checkpoint's weights act on fresh
episodes of the eval env seeded ``seed + EVAL_SEED_OFFSET`` (the training seed's eval env starts
there too). ``last_eval=true`` instead takes the weights and the eval env's RandomState of the
training run's last evaluation, both kept in every checkpoint: with as many episodes, it reproduces
that evaluation's return. Exit 0, or 2 on bad input with one line (nothing written).
"""

from __future__ import annotations

import dataclasses
import re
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
# (eval key, task key) a user may change; the rest of task.* defines the training
TASK_KEYS_ALLOWED = (("task", "name"), ("camera_id", "camera_id"))


@dataclass(kw_only=True)
class EvalMlflow:
    tracking_uri: str | None = None
    experiment_name: str | None = None


@dataclass(kw_only=True)
class EvalConfig:
    checkpoint: str | None = None
    run_id: str | None = None
    episodes: int = setting(10, POSITIVE_INT)
    seed: int | None = setting(None, Allowed(lambda v: v is None or v >= 0, "null or an integer >= 0"))
    last_eval: bool = False
    video: bool = True
    video_render_size: int | None = setting(None, Allowed(lambda v: v is None or v >= 16, "null or >= 16"))
    agent: str | None = None
    task: str | None = None
    camera_id: int | None = setting(None, Allowed(lambda v: v is None or v >= 0, "null or an integer >= 0"))
    mlflow: EvalMlflow = setting(EvalMlflow)
    out_dir: str = "eval-runs"


# What each key means, for --help (tests/test_eval_cli.py checks that every key has a line)
KEY_HELP = {
    "checkpoint": "a .ckpt file, or a run's checkpoint folder (its final.ckpt, else the newest frame-*.ckpt)",
    "run_id": "or: the final.ckpt artifact of this MLflow training run (give exactly one of the two)",
    "episodes": "deterministic episodes to run",
    "seed": "the eval env's seed is seed + 1000 as in training (null: the training run's seed)",
    "last_eval": "true: the weights and eval-env state of the run's last evaluation (reproduces its return)",
    "video": "log the first episode as an MP4 (videos/step_<frame>.mp4)",
    "video_render_size": "null: the agent's own pixels; N: render the video at NxN from the same camera",
    "agent": "if given, the checkpoint's agent must be this one",
    "task": "another task with the same action and observation shapes (null: the training task)",
    "camera_id": "another camera of the task (null: the training run's)",
    "mlflow.tracking_uri": "null: $MLFLOW_TRACKING_URI, else sqlite:///<cwd>/mlflow.db",
    "mlflow.experiment_name": "null: the training run's experiment",
    "out_dir": "where videos are written before they are logged",
}
TYPE_TEXT = {"bool": "true or false", "str": "a string", "str | None": "a string or null"}
EVAL_CONFIG_NAME = "shiftnorm_eval"  # EvalConfig's defaults, in Hydra's config store


class EvalInputError(ValueError):
    """Bad input: one line, exit 2."""


def _flat_keys(cls: type = EvalConfig, prefix: str = "") -> list[tuple[str, Any, str]]:
    """(key, default, allowed) of every key of the schema, nested keys dotted."""
    out = []
    for f in dataclasses.fields(cls):
        if f.default_factory is not dataclasses.MISSING:
            out += _flat_keys(f.default_factory, f"{prefix}{f.name}.")
        else:
            allowed = f.metadata.get("allowed")
            out.append((f"{prefix}{f.name}", f.default, allowed.text if allowed else TYPE_TEXT[f.type]))
    return out


def help_text() -> str:
    lines = [
        __doc__.split("\n\n")[0],
        "",
        "usage: shiftnorm-eval checkpoint=<...> | run_id=<...> [key=value ...]",
        "",
    ]
    lines.append("keys (default; allowed):")
    for key, default, allowed in _flat_keys():
        shown = "null" if default is None else str(default).lower() if isinstance(default, bool) else default
        lines.append(f"  {key}={shown}  ({allowed})")
        lines.append(f"      {KEY_HELP[key]}")
    return "\n".join(lines)


def _hydra_problem(exc: Exception, argv: list[str]) -> str:
    """One line for an override Hydra refused."""
    text = str(exc)
    unknown = re.search(r"Could not override '([^']+)'", text)
    if unknown:
        key = unknown.group(1)
        given = next((a for a in argv if a.split("=", 1)[0].lstrip("+~") == key), key)
        keys = ", ".join(k for k, _, _ in _flat_keys())
        return f"{given}: unknown key (allowed: {keys}; shiftnorm-eval --help)"
    first = text.strip().splitlines()[0] if text.strip() else exc.__class__.__name__
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    parser = OverridesParser.create()
    for arg in argv:  # name the override Hydra could not parse
        try:
            parser.parse_override(arg)
        except HydraException:
            return f"{arg}: not a valid override ({first}); overrides are key=value, as shiftnorm-train's"
    return first


def parse(argv: list[str]) -> EvalConfig:
    """The overrides, composed by Hydra over EvalConfig's defaults, then validated."""
    from hydra import compose, initialize
    from hydra.core.config_store import ConfigStore
    from hydra.errors import HydraException

    ConfigStore.instance().store(name=EVAL_CONFIG_NAME, node=OmegaConf.create(defaults(EvalConfig)))
    try:
        with initialize(version_base="1.3", config_path=None):
            composed = compose(config_name=EVAL_CONFIG_NAME, overrides=list(argv))
    except HydraException as exc:  # a malformed override, an unknown key
        raise EvalInputError(_hydra_problem(exc, argv)) from None
    merged = OmegaConf.to_container(composed, resolve=True)
    errors: list[str] = []
    check_mapping(merged, EvalConfig, "", errors)
    if errors:
        raise EvalInputError(errors[0])
    if (merged["checkpoint"] is None) == (merged["run_id"] is None):
        raise EvalInputError("give exactly one of checkpoint=<folder or .ckpt> and run_id=<MLflow run id>")
    mlflow = EvalMlflow(**merged.pop("mlflow"))
    return EvalConfig(**merged, mlflow=mlflow)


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
    for key, task_key in TASK_KEYS_ALLOWED:
        value = getattr(args, key)
        if value is not None:
            cfg.task[task_key] = value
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
            f"task={loaded.cfg.task.name}: action shape {env.action_shape} and observation shape "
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
    if "--help" in argv or "-h" in argv:
        print(help_text())
        return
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
