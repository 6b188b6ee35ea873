"""`shiftnorm-pipeline export` reads each cell's training run, whatever else shares the cell's tags:
an evaluation run logged later (shiftnorm-eval tags its runs with the same agent, task and seed), or a
newer partial relaunch of the same cell. Real MLflow store (SQLite); the runs are written with the
tags, params and metrics that shiftnorm-train and shiftnorm-eval write."""

from __future__ import annotations

import json
import time
from pathlib import Path

import mlflow
import yaml

from shiftnorm.pipeline.cli import export_from_mlflow, main

EXPERIMENT = "grid"


def _params(tmp_path: Path) -> Path:
    path = tmp_path / "params.yaml"
    profile = {
        "name": "g",
        "agents": ["drqv2"],
        "tasks": ["cartpole_swingup"],
        "seeds": [1, 2, 3],
        "train": {},
    }
    path.write_text(yaml.safe_dump({"profile": profile}))
    return path


def _training_run(client, exp: str, seed: int, status: str, returns: list[float], kind: bool = True) -> str:
    tags = {"agent": "drqv2", "task": "cartpole_swingup", "seed": str(seed)}
    if kind:  # runs from before the run_kind tag have none
        tags["run_kind"] = "train"
    run_id = client.create_run(
        exp, tags={**tags, "mlflow.runName": f"drqv2-cartpole_swingup-s{seed}"}
    ).info.run_id
    client.log_param(run_id, "task.num_train_frames", 1000)
    client.log_param(run_id, "task.action_repeat", 2)
    for i, value in enumerate(returns):
        client.log_metric(run_id, "eval/episode_reward", value, step=500 * i)
    client.set_terminated(run_id, status)
    time.sleep(0.01)  # distinct start times: "newest" is by start time
    return run_id


def _eval_run(client, exp: str, seed: int, of: str, kind: bool = True) -> str:
    tags = {"agent": "drqv2", "task": "cartpole_swingup", "seed": str(seed), "evaluated_run_id": of}
    if kind:
        tags["run_kind"] = "eval"
    run_id = client.create_run(exp, tags=tags).info.run_id
    client.log_param(run_id, "episodes", 10)
    client.log_metric(run_id, "eval/episode_reward", 999.0, step=1000)
    client.set_terminated(run_id, "FINISHED")
    time.sleep(0.01)
    return run_id


def test_export_takes_the_finished_training_run_never_an_evaluation_or_a_partial_relaunch(
    tmp_path, capsys, monkeypatch
):
    uri = f"sqlite:///{tmp_path}/mlflow.db"
    client = mlflow.MlflowClient(uri)
    exp = client.create_experiment(EXPERIMENT, artifact_location=(tmp_path / "mlruns").as_uri())
    # seed 1: finished training, then a partial relaunch, then an evaluation of the finished one
    finished = _training_run(client, exp, 1, "FINISHED", [1.0, 2.0, 3.0])
    relaunch = _training_run(client, exp, 1, "KILLED", [7.0])
    evaluation = _eval_run(client, exp, 1, finished)
    # seed 2: only a run still going (a grid being exported early), then an old-style evaluation run
    running = _training_run(client, exp, 2, "RUNNING", [4.0, 5.0], kind=False)
    _eval_run(client, exp, 2, running, kind=False)
    # seed 3: only an evaluation run (its training was in another experiment)
    _eval_run(client, exp, 3, "elsewhere")

    exported, absent, skipped = export_from_mlflow(_params(tmp_path), uri, EXPERIMENT, tmp_path / "results")

    assert exported == ["drqv2-cartpole_swingup-s1", "drqv2-cartpole_swingup-s2"]
    assert absent == ["drqv2-cartpole_swingup-s3"]
    s1 = json.loads((tmp_path / "results/g/drqv2-cartpole_swingup-s1/metrics.json").read_text())
    assert s1["run_id"] == finished and s1["status"] == "FINISHED" and s1["final_eval_return"] == 3.0
    s2 = json.loads((tmp_path / "results/g/drqv2-cartpole_swingup-s2/metrics.json").read_text())
    assert s2["run_id"] == running and s2["status"] == "RUNNING" and s2["final_eval_return"] == 5.0
    text = "\n".join(skipped)
    assert f"s1: run {evaluation}: an evaluation run (of {finished})" in text
    assert f"s1: run {relaunch}: training, KILLED, not FINISHED" in text
    assert f"s2: no FINISHED training run: took the newest, {running} (RUNNING)" in text
    assert "s3: run " in text and "an evaluation run (of elsewhere)" in text

    # the CLI prints what it passed over and why (it writes results/ under the working directory)
    monkeypatch.chdir(tmp_path)
    main(["export", "--tracking-uri", uri, "--experiment", EXPERIMENT, "--params", str(_params(tmp_path))])
    out = capsys.readouterr().out
    assert f"skipped drqv2-cartpole_swingup-s1: run {evaluation}: an evaluation run" in out
    assert "exported 2 runs" in out and "no run for 1: drqv2-cartpole_swingup-s3" in out
