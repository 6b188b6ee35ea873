"""``perf.concurrent_eval``: evaluations on their own thread give a sequential run's returns, and
training is unchanged (the same tiny run both ways logs identical metrics)."""

from __future__ import annotations

import threading
import time

import mlflow
import pytest
import torch

from shiftnorm.data.batch import EvalRecord
from shiftnorm.data.eval_worker import EvalWorker

from .conftest import FINISHED_TINY, tiny_run


def _metrics(client: mlflow.MlflowClient, run_id: str) -> dict[str, list[tuple[int, float]]]:
    keys = client.get_run(run_id).data.metrics
    return {
        k: sorted((m.step, m.value) for m in client.get_metric_history(run_id, k))
        for k in keys
        if not k.startswith("perf/")  # wall-clock rates
    }


@pytest.mark.system
def test_concurrent_evaluation_matches_the_sequential_run(finished_tiny_run, tmp_path_factory):
    _, sequential, launch = finished_tiny_run
    client_seq = mlflow.MlflowClient(f"sqlite:///{launch}/mlflow.db")
    concurrent_launch = tmp_path_factory.mktemp("concurrent")
    _, concurrent, client = tiny_run(concurrent_launch, [*FINISHED_TINY, "perf.concurrent_eval=true"])
    assert concurrent.status == "FINISHED"
    seq, con = _metrics(client_seq, sequential.run_id), _metrics(client, concurrent.run_id)
    assert [s for s, _ in con["eval/episode_reward"]] == [0, 1000]
    assert con == seq  # every eval return and every training metric, exactly
    videos = sorted(a.path for a in client.list_artifacts(concurrent.run_id, "videos"))
    assert videos == ["videos/step_0.mp4", "videos/step_1000.mp4"]  # written from the eval thread
    # the last evaluation's snapshot is the weights the sequential evaluation acted with
    a, b = sequential.agent.last_eval, concurrent.agent.last_eval
    assert a["frame"] == b["frame"] == 1000 and a["episode_reward"] == b["episode_reward"]
    for key, value in a["state_dict"].items():
        assert torch.equal(value, b["state_dict"][key]), key


def _record(frame: int) -> EvalRecord:
    return EvalRecord(frame, float(frame), 1000.0, 1)


def test_eval_worker_runs_one_evaluation_at_a_time_and_reraises_errors():
    snapshots = []

    def snapshot():
        snapshots.append(len(snapshots))
        return (lambda obs, step, eval_mode: None), {"w": torch.tensor(float(len(snapshots)))}

    worker = EvalWorker(snapshot)
    release = threading.Event()

    def slow(policy):
        release.wait(10)
        return _record(0)

    assert worker.start(slow) is None and worker.busy and worker.poll() is None
    release.set()
    finished = worker.start(lambda policy: _record(500))  # waits for the first one, returns it
    assert finished.frame == 0 and finished.weights["w"].item() == 1.0
    deadline = time.monotonic() + 10
    while (record := worker.poll()) is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert record.frame == 500 and record.weights["w"].item() == 2.0 and not worker.busy

    def broken(policy):
        raise RuntimeError("render failed")

    worker.start(broken)
    with pytest.raises(RuntimeError, match="render failed"):
        worker.wait()
    assert not worker.busy and worker.wait() is None
