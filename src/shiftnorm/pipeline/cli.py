"""``shiftnorm-pipeline``: the commands of the DVC stages in ``dvc.yaml``.

``shiftnorm-pipeline train --agent A --task T --seed S`` trains one cell of the profile grid that
``params.yaml`` holds, then writes that run's stage outputs to ``results/<profile>/<A>-<T>-s<S>/``:

- ``metrics.json``: status, frames reached, final eval return (``dvc metrics show``);
- ``eval.csv``: ``frame,env_step,episode_reward``, one row per evaluation (``dvc plots show``);
- ``shift.csv``: ``frame,mu_x,mu_y,sigma_x,sigma_y`` of the learned shift (header only for agents
  without one);
- ``run/``: the run's log, composed config and evaluation videos (``videos/step_<frame>.mp4``).

The profile comes from ``params.yaml``, never from ``conf/profile``: ``dvc repro`` does not compose
(only ``dvc exp run`` does), so a Hydra app that composed the profile itself would silently ignore
``dvc exp run -S``. ``shiftnorm-pipeline params`` writes ``params.yaml`` from ``conf/pipeline.yaml``
for ``dvc repro`` users.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import os
import shlex
import sys
from pathlib import Path
from typing import Any

import yaml
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from shiftnorm.config.compose import compose_config
from shiftnorm.pipeline import grid
from shiftnorm.pipeline.grid import PROFILE_KEYS, RESULTS_DIR, ProfileError, run_folder, run_name
from shiftnorm.pipeline.run_selection import training_run_of_cell
from shiftnorm.runtime.tracking import flatten, resolve_tracking_uri
from shiftnorm.runtime.videos import VIDEO_DIR, newest_video, video_frame

SHIFT_SERIES = ("mu_x", "mu_y", "sigma_x", "sigma_y")  # logged as aug/<name> by agents with a learned shift

log = logging.getLogger("shiftnorm")


class PipelineError(ValueError):
    """Bad params.yaml or arguments: one line that names the bad key or value."""


def compose_params(overrides: list[str] | None = None) -> dict[str, Any]:
    """conf/pipeline.yaml composed as DVC composes it (resolved, no ``hydra`` node)."""
    cfg = compose_config(overrides, config_name="pipeline")
    return OmegaConf.to_container(cfg, resolve=True)


def write_params(path: Path, overrides: list[str] | None = None) -> None:
    text = yaml.safe_dump(compose_params(overrides), sort_keys=False)
    _atomic_write(path, text)


def load_profile(params_path: Path) -> dict[str, Any]:
    """params.yaml's profile as a mapping, checked by ``shiftnorm.pipeline.grid``; PipelineError otherwise."""
    try:
        return grid.load_profile(params_path).as_mapping()
    except ProfileError as exc:
        if exc.missing:  # whoever edits a profile by hand is told every key it needs
            raise PipelineError(
                f"{params_path}: key '{exc.missing}' is missing; a profile has {PROFILE_KEYS}"
            ) from None
        raise PipelineError(str(exc)) from None


def training_config(profile: dict[str, Any], agent: str, task: str, seed: int) -> DictConfig:
    """conf/config.yaml for this cell, with the profile's ``train`` values on top and fixed paths."""
    from hydra.errors import HydraException

    for key, value, allowed in (("agent", agent, "agents"), ("task", task, "tasks"), ("seed", seed, "seeds")):
        if value not in profile[allowed]:
            raise PipelineError(f"--{key} {value!r} is not in profile.{allowed} {profile[allowed]}")
    try:
        cfg = compose_config([f"agent={agent}", f"task={task}", f"seed={seed}"])
    except HydraException as exc:
        raise PipelineError(f"cannot compose agent={agent} task={task}: {str(exc).splitlines()[0]}") from None
    name = profile["name"]
    fixed = {
        "run_dir": f"{RESULTS_DIR}/{name}/{run_name(agent, task, seed)}/run",
        # apart from ad-hoc runs of the same name, so resume=auto only continues this profile's run
        "checkpoint": {"dir": f"checkpoints/pipeline/{name}/{run_name(agent, task, seed)}"},
        "mlflow": {"experiment_name": f"shiftnorm-{name}"},
    }
    try:
        return OmegaConf.merge(cfg, fixed, profile["train"])
    except OmegaConfBaseException as exc:
        raise PipelineError(f"profile.train: {str(exc).splitlines()[0]}") from None


# What bounds the learned shift's drift (issue: Adam at 2e-6 moves mu, sigma ~2e-6 px per update at
# most), read from the flattened config: the MLflow run's params (strings) or the composed config.
SHIFT_SETTINGS = {
    "aug_optimizer": ("agent.model.aug_optimizer", str),
    "aug_lr": ("agent.model.aug_lr", float),
    "num_seed_frames": ("agent.loop.num_seed_frames", int),
    "update_every_steps": ("agent.loop.update_every_steps", int),
    # the unit mu, sigma are optimized in and what converts it to pixels (an Adam step is ~lr units)
    "shift_units": ("agent.model.shift_units", str),
    "image_size": ("env.image_size", int),
    "shift_pad": ("agent.model.shift_pad", int),
}
# what a run recorded before agent.model.shift_units existed was optimized in (older runs' params lack it)
SHIFT_SETTINGS_BEFORE_UNITS = {"agent.model.shift_units": "pixels"}


def grid_overrides(profile: dict[str, Any]) -> list[str]:
    """The profile's grid as ``shiftnorm-train -m`` overrides: its agents, tasks and seeds as sweeps,
    then every value of its ``train`` block. A cluster grid launched with these trains exactly the
    cells that ``dvc repro`` would, so their export is the same stage outputs (docs/cluster.md)."""
    sweeps = [f"{key}={','.join(str(v) for v in profile[many])}"
              for key, many in (("agent", "agents"), ("task", "tasks"), ("seed", "seeds"))]  # fmt: skip
    values = []
    for key, value in flatten(profile["train"]).items():
        if isinstance(value, (list, dict)) or value is None:
            raise PipelineError(f"profile.train.{key}: {value!r} cannot be one override (scalars only)")
        text = str(value).lower() if isinstance(value, bool) else str(value)
        values.append(f"{key}={text}")
    return sweeps + values


def shift_settings(flat: dict[str, Any]) -> dict[str, Any]:
    """``{"shift_optimizer": {...}}`` for agents with a learned shift, else ``{}``."""
    if SHIFT_SETTINGS["aug_optimizer"][0] not in flat:
        return {}
    flat = SHIFT_SETTINGS_BEFORE_UNITS | dict(flat)
    return {
        "shift_optimizer": {
            name: kind(float(flat[key])) if kind is int else kind(flat[key])
            for name, (key, kind) in SHIFT_SETTINGS.items()
        }
    }


def export_run(client: Any, run_id: str, folder: Path, summary: dict[str, Any]) -> None:
    """The run's eval curve, shift trajectory and summary from MLflow into the stage's output files."""
    action_repeat = summary["action_repeat"]
    evals = _series(client, run_id, "eval/episode_reward")
    rows = [(frame, frame // action_repeat, value) for frame, value in evals]
    _write_csv(folder / "eval.csv", ("frame", "env_step", "episode_reward"), rows)
    shift = {name: dict(_series(client, run_id, f"aug/{name}")) for name in SHIFT_SERIES}
    frames = sorted(set.intersection(*(set(s) for s in shift.values())))
    _write_csv(
        folder / "shift.csv",
        ("frame", *SHIFT_SERIES),
        [(f, *(shift[n][f] for n in SHIFT_SERIES)) for f in frames],
    )
    export_final_video(client, run_id, folder)  # the report reads its frame from the file name
    run = client.get_run(run_id)
    tags = sorted(run.data.tags.items())
    environment = {k.removeprefix("env."): v for k, v in tags if k.startswith("env.")}
    summary = {
        **summary,
        "experiment_id": run.info.experiment_id,
        "final_eval_return": rows[-1][2] if rows else None,
        "final_eval_frame": rows[-1][0] if rows else None,
        # what produced it (runtime/environment.py: the newest invocation's env.* tags)
        "environment": environment,
    }
    _atomic_write(folder / "metrics.json", json.dumps(summary, indent=2) + "\n")


def export_final_video(client: Any, run_id: str, folder: Path) -> int | None:
    """The frame of the run's newest evaluation video in ``run/videos/``; a run trained elsewhere
    (``export_from_mlflow``) gets that one video downloaded from its MLflow run first."""
    local = newest_video(folder / "run" / VIDEO_DIR)
    if local is not None:
        return local[0]
    remote = {}
    for artifact in client.list_artifacts(run_id, VIDEO_DIR):
        frame = video_frame(Path(artifact.path).name)
        if frame is not None:
            remote[frame] = artifact.path
    if not remote:
        return None
    frame = max(remote)
    target = folder / "run" / VIDEO_DIR
    target.mkdir(parents=True, exist_ok=True)
    client.download_artifacts(run_id, remote[frame], str(folder / "run"))
    return frame


def export_from_mlflow(
    params_path: Path, tracking_uri: str, experiment: str, results_root: Path
) -> tuple[list[str], list[str], list[str]]:
    """Write the results folder of every grid cell from its training run in MLflow.

    For grids trained outside DVC (``shiftnorm-train -m`` on a cluster): runs are matched by their
    agent, task and seed tags, and the training run among them is chosen by
    ``shiftnorm.pipeline.run_selection`` (never an evaluation run; a FINISHED run over a newer partial
    relaunch). Returns (exported, not found, runs passed over with the reason); cells with no
    training run are left absent, so the report lists them as missing.
    """
    from mlflow.tracking import MlflowClient

    profile = load_profile(params_path)
    client = MlflowClient(tracking_uri)
    found = client.get_experiment_by_name(experiment)
    if found is None:
        raise PipelineError(f"--experiment {experiment!r}: no such experiment in {tracking_uri}")
    exported, absent, skipped = [], [], []
    for agent in profile["agents"]:
        for task in profile["tasks"]:
            for seed in profile["seeds"]:
                name = run_name(agent, task, seed)
                run, passed_over = training_run_of_cell(client, found.experiment_id, agent, task, seed)
                skipped += [f"{name}: {line}" for line in passed_over]
                if run is None:
                    absent.append(name)
                    continue
                folder = run_folder(results_root, profile["name"], agent, task, seed)
                folder.mkdir(parents=True, exist_ok=True)
                params = run.data.params
                steps = [m.step for key in ("eval/episode_reward", "train/episode_reward")
                         for m in client.get_metric_history(run.info.run_id, key)]  # fmt: skip
                summary = {
                    "agent": agent,
                    "task": task,
                    "seed": seed,
                    "status": run.info.status,
                    "frames": max(steps, default=0),
                    "num_train_frames": int(params["task.num_train_frames"]),
                    "action_repeat": int(params["task.action_repeat"]),
                    "run_id": run.info.run_id,
                    **shift_settings(params),
                }
                export_run(client, run.info.run_id, folder, summary)
                exported.append(name)
    return exported, absent, skipped


def _series(client: Any, run_id: str, key: str) -> list[tuple[int, float]]:
    """(frame, value) by frame; a metric logged twice at one frame (a resume after SIGKILL
    re-logs what followed the checkpoint, with the same values) counts once, the latest."""
    by_frame = {
        m.step: m.value for m in sorted(client.get_metric_history(run_id, key), key=lambda m: m.timestamp)
    }
    return sorted(by_frame.items())


def _write_csv(path: Path, header: tuple[str, ...], rows: list[tuple]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        writer.writerows(rows)
    os.replace(tmp, path)


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def train_cell(params_path: Path, agent: str, task: str, seed: int, launch_dir: Path) -> int:
    """Train one grid cell and write its outputs; returns the training's exit code."""
    import torch
    from mlflow.tracking import MlflowClient

    from shiftnorm.runtime.progress import quiet_library_output
    from shiftnorm.train import run

    quiet_library_output()
    profile = load_profile(params_path)
    cfg = training_config(profile, agent, task, seed)
    folder = run_folder(launch_dir / RESULTS_DIR, profile["name"], agent, task, seed)
    torch.set_float32_matmul_precision("high")
    outcome = run(cfg, launch_dir)  # validates first: exit 2 on bad values, nothing written
    summary = {
        "agent": agent,
        "task": task,
        "seed": seed,
        "status": outcome.status,
        "frames": outcome.frames,
        "num_train_frames": int(cfg.task.num_train_frames),
        "action_repeat": int(cfg.task.action_repeat),
        "run_id": outcome.run_id,
        **shift_settings(flatten(OmegaConf.to_container(cfg, resolve=True))),
    }
    client = MlflowClient(resolve_tracking_uri(cfg.mlflow.tracking_uri, launch_dir))
    export_run(client, outcome.run_id, folder, summary)
    log.info(
        "%s: %s at %d frames; outputs in %s",
        run_name(agent, task, seed),
        outcome.status,
        outcome.frames,
        folder,
    )
    return outcome.exit_code


def build_parser() -> argparse.ArgumentParser:
    """``shiftnorm-pipeline``'s arguments (the docs' commands are parsed with it in the tests)."""
    parser = argparse.ArgumentParser(prog="shiftnorm-pipeline", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p_train = sub.add_parser("train", help="train one cell of the profile grid and write its stage outputs")
    p_train.add_argument("--agent", required=True)
    p_train.add_argument("--task", required=True)
    p_train.add_argument("--seed", required=True, type=int)
    p_train.add_argument("--params", type=Path, default=Path("params.yaml"))
    p_export = sub.add_parser(
        "export", help="write results/ for every grid cell from MLflow runs (cluster grids)"
    )
    p_export.add_argument("--tracking-uri", required=True, help="e.g. http://tracking-host:5000")
    p_export.add_argument("--experiment", default="shiftnorm", help="MLflow experiment of the runs")
    p_export.add_argument("--params", type=Path, default=Path("params.yaml"))
    p_over = sub.add_parser(
        "overrides", help="print the profile's grid as shiftnorm-train -m overrides (cluster grids)"
    )
    p_over.add_argument("--params", type=Path, default=Path("params.yaml"))
    p_params = sub.add_parser(
        "params", help="write params.yaml from conf/pipeline.yaml (profile=NAME to switch)"
    )
    p_params.add_argument("--out", type=Path, default=Path("params.yaml"))
    p_params.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. profile=paper")
    return parser


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, stream=sys.stdout, format="[%(asctime)s][%(name)s] %(message)s")
    try:
        if args.command == "params":
            write_params(args.out, args.overrides)
            print(f"wrote {args.out}")
            return
        if args.command == "overrides":
            print(" ".join(shlex.quote(o) for o in grid_overrides(load_profile(args.params))))
            return
        if args.command == "export":
            done, absent, skipped = export_from_mlflow(
                args.params, args.tracking_uri, args.experiment, Path(RESULTS_DIR)
            )
            for line in skipped:
                print(f"skipped {line}")
            print(
                f"exported {len(done)} runs to {RESULTS_DIR}/; no run for {len(absent)}: {' '.join(absent)}"
            )
            return
        code = train_cell(args.params, args.agent, args.task, args.seed, Path.cwd())
    except PipelineError as exc:
        print(f"shiftnorm-pipeline: {exc}", file=sys.stderr)
        sys.exit(2)
    if code:
        sys.exit(code)


if __name__ == "__main__":
    main()
