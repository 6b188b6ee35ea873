"""The DVC pipeline: params.yaml in sync with conf/, every profile's grid valid, one real cell's outputs."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import mlflow
import pytest
import torch
import yaml

from shiftnorm.config.validate import validate
from shiftnorm.pipeline.cli import (
    PipelineError,
    compose_params,
    export_from_mlflow,
    load_profile,
    train_cell,
    training_config,
)
from shiftnorm.report.cli import main as report_main

REPO = Path(__file__).resolve().parents[1]
PROFILES = sorted(p.stem for p in (REPO / "conf" / "profile").glob("*.yaml"))
DVC = Path(sys.executable).with_name("dvc")


def test_committed_params_yaml_is_conf_composed():
    # dvc repro reads params.yaml but never composes it: a stale one would run another grid
    committed = yaml.safe_load((REPO / "params.yaml").read_text())
    assert committed == compose_params(), "params.yaml is stale: run `make params`"
    assert committed["profile"]["name"] == "smoke"


def test_profiles_have_the_issue_grids():
    paper = compose_params(["profile=paper"])["profile"]
    assert len(paper["agents"]) * len(paper["tasks"]) * len(paper["seeds"]) == 4 * 9 * 5
    assert set(paper["agents"]) == {"shiftnorm", "drqv2", "sac", "ddpg"} and paper["train"] == {}
    ablation = compose_params(["profile=ablation"])["profile"]
    assert set(ablation["agents"]) == {"shiftnorm_critic", "shiftnorm_xstats", "shiftnorm_hdist", "shiftnorm"}
    assert len(ablation["tasks"]) == 5 and len(ablation["seeds"]) == 5


@pytest.mark.parametrize("name", PROFILES)
def test_every_cell_of_every_profile_composes_and_validates(name):
    profile = compose_params([f"profile={name}"])["profile"]
    for agent in profile["agents"]:
        for task in profile["tasks"]:
            cfg = training_config(profile, agent, task, profile["seeds"][0])
            validate(cfg, on_this_machine=False)  # raises ConfigError, with every bad key, on a profile typo
            assert cfg.run_dir == f"results/{name}/{agent}-{task}-s{profile['seeds'][0]}/run"
            assert cfg.checkpoint.dir.startswith(f"checkpoints/pipeline/{name}/")
            if name == "paper":  # the paper profile changes nothing in conf/
                assert cfg.task.num_train_frames in (1_000_000, 3_000_000)
                assert cfg.agent.replay.batch_size in (128, 256)


@pytest.mark.system
@pytest.mark.parametrize("name", PROFILES)
def test_dvc_grid_follows_the_profile(tmp_path, name):
    for f in ("dvc.yaml", ".dvc/config"):
        (tmp_path / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(REPO / f, tmp_path / f)
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(compose_params([f"profile={name}"])))
    subprocess.run([str(DVC), "config", "core.no_scm", "true"], cwd=tmp_path, check=True)  # no git here
    out = subprocess.run(
        [str(DVC), "stage", "list", "--name-only"], cwd=tmp_path, capture_output=True, text=True, check=True
    ).stdout.split()
    profile = load_profile(tmp_path / "params.yaml")
    cells = len(profile["agents"]) * len(profile["tasks"]) * len(profile["seeds"])
    assert len(out) == cells + 1 and out[-1] == "report"
    assert f"train@{profile['agents'][0]}-{profile['tasks'][0]}-{profile['seeds'][0]}" in out


def _params(tmp_path: Path, profile: dict) -> Path:
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump({"profile": profile}))
    return path


TINY_TRAIN = {
    "agent": {
        "replay": {"batch_size": 8, "capacity": 5000},
        "model": {"hidden_dim": 32, "feature_dim": 16, "num_expl_steps": 100},
        "loop": {"num_seed_frames": 400},
    },
    "task": {"num_train_frames": 1000},
    "eval_every_frames": 500,
    "num_eval_episodes": 1,
    "log_every_frames": 100,
    "checkpoint": {"every_frames": 0},  # only on a stop (the default 100k would never trigger)
    # CHEAP_PIXELS and SMALL_PIXELS (conftest): the cell's outputs are tested, not the 84 px network
    "env": {
        "image_size": 48,
        "render": {"shadows": False, "reflections": False, "skybox": False, "multisampling": False},
    },
}


@pytest.mark.system
def test_bad_params_give_one_line_errors(tmp_path):
    with pytest.raises(PipelineError, match="no such file"):
        load_profile(tmp_path / "absent.yaml")
    with pytest.raises(PipelineError, match=r"'profile.seeds' is missing"):
        load_profile(
            _params(tmp_path, {"name": "x", "agents": ["drqv2"], "tasks": ["cartpole_swingup"], "train": {}})
        )
    profile = {"name": "x", "agents": ["drqv2"], "tasks": ["cartpole_swingup"], "seeds": [1], "train": {}}
    with pytest.raises(PipelineError, match=r"--seed 3 is not in profile.seeds \[1\]"):
        training_config(profile, "drqv2", "cartpole_swingup", 3)
    with pytest.raises(PipelineError, match="profile.train: .*batch_sise"):
        training_config(
            {**profile, "train": {"agent": {"replay": {"batch_sise": 8}}}}, "drqv2", "cartpole_swingup", 1
        )
    # the CLI: one line on stderr, exit 2, nothing written
    proc = subprocess.run(
        [sys.executable, "-m", "shiftnorm.pipeline", "train", "--agent", "sac", "--task", "cartpole_swingup"]
        + ["--seed", "1", "--params", str(_params(tmp_path, profile))],
        cwd=tmp_path,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "shiftnorm-pipeline: --agent 'sac' is not in profile.agents ['drqv2']"
    ]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["params.yaml"]


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


SHIFT_STARTS = (("sigma", "aug/grad_norm_sigma", 2.581988897), ("mu", "aug/grad_norm_mu", 0.0))


def assert_shift_within_its_sgd_bound(client, run_id: str, shift: list[dict]) -> None:
    # SGD at aug_lr moves rho by lr * |grad| per update and sigma = softplus(rho) by less (its slope
    # sigmoid(rho) < 1), so |sigma_t - sigma_0| <= lr * sum of the logged gradient norms over updates
    # (interval means times the interval's updates, one per 4 frames from frame 400; 1.25: slack for
    # the partial intervals at either end). The same for mu around mu_0 = 0.
    for series, key, start in SHIFT_STARTS:
        moved, total, prev = 0.0, 0.0, 400
        for m in sorted(client.get_metric_history(run_id, key), key=lambda m: m.step):
            total += m.value * (m.step - prev) / 4
            prev = m.step
        bound = 1.25 * 2e-6 * total
        for axis in ("x", "y"):
            drift = [abs(float(r[f"{series}_{axis}"]) - start) for r in shift]
            assert max(drift) <= bound, (series, axis, max(drift), bound)
            moved = max(moved, drift[-1])
        assert moved > 0.0, series  # the shift does learn: neither mu nor sigma is frozen


@pytest.mark.system
def test_one_cell_writes_its_stage_outputs_and_the_report_reads_them(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    profile = {
        "name": "tiny",
        "agents": ["shiftnorm"],
        "tasks": ["cartpole_swingup"],
        "seeds": [3],
        "train": TINY_TRAIN,
    }
    params = _params(tmp_path, profile)
    assert train_cell(params, "shiftnorm", "cartpole_swingup", 3, tmp_path) == 0

    folder = tmp_path / "results" / "tiny" / "shiftnorm-cartpole_swingup-s3"
    summary = json.loads((folder / "metrics.json").read_text())
    assert summary["status"] == "FINISHED" and summary["frames"] == 1000 and summary["action_repeat"] == 2
    assert summary["shift_optimizer"] == {  # what the report needs to state the shift's allowed drift
        "aug_optimizer": "sgd",
        "aug_lr": pytest.approx(2e-6),
        "num_seed_frames": 400,
        "update_every_steps": 2,
        "shift_units": "pixels",
        "image_size": 48,
        "shift_pad": 4,
    }
    evals = _rows(folder / "eval.csv")
    assert [(int(r["frame"]), int(r["env_step"])) for r in evals] == [(0, 0), (500, 250), (1000, 500)]
    client = mlflow.MlflowClient(f"sqlite:///{tmp_path}/mlflow.db")
    run = client.get_run(summary["run_id"])
    assert run.info.status == "FINISHED" and run.info.run_name == "shiftnorm-cartpole_swingup-s3"
    assert client.get_experiment(run.info.experiment_id).name == "shiftnorm-tiny"
    history = client.get_metric_history(summary["run_id"], "eval/episode_reward")
    assert [float(r["episode_reward"]) for r in evals] == pytest.approx([m.value for m in history])
    assert summary["final_eval_return"] == pytest.approx(history[-1].value)
    env_tags = {k.removeprefix("env."): v for k, v in run.data.tags.items() if k.startswith("env.")}
    assert summary["environment"] == env_tags and summary["environment"]["torch"] == torch.__version__
    shift = _rows(folder / "shift.csv")
    assert shift and all(400 <= int(r["frame"]) <= 1000 for r in shift)
    assert_shift_within_its_sgd_bound(client, summary["run_id"], shift)
    assert (folder / "run" / "train.log").is_file() and (folder / "run" / "config.yaml").is_file()

    # the same files from the MLflow store alone (how cluster grids trained with -m reach the report)
    written = {f: (folder / f).read_text() for f in ("metrics.json", "eval.csv", "shift.csv")}
    exported, absent, _ = export_from_mlflow(
        params, f"sqlite:///{tmp_path}/mlflow.db", "shiftnorm-tiny", tmp_path / "exported"
    )
    assert exported == ["shiftnorm-cartpole_swingup-s3"] and absent == []
    again = tmp_path / "exported" / "tiny" / "shiftnorm-cartpole_swingup-s3"
    assert {f: (again / f).read_text() for f in written} == written

    out = tmp_path / "report"
    report_main(
        ["--params", str(params), "--runs", str(tmp_path / "results"), "--out", str(out), "--reps", "50"]
    )
    page = (out / "README.md").read_text()
    assert "shiftnorm-cartpole_swingup-s3" in page
    assert (out / "figures" / "learning_curves.png").stat().st_size > 1000
    assert (out / "figures" / "shift_shiftnorm-cartpole_swingup-s3.png").stat().st_size > 1000
