"""The cluster smoke's steps that watch Slurm and the MLflow server (scripts/cluster/smoke.sh).

``preempt``: once two grid jobs are running and both have passed their seed frames (updates began, so
a stop checkpoints), submit a job to the higher-tier partition. Slurm itself preempts a grid job: its
slurmd sends USR2, submitit's preemption signal (``SlurmctldParameters=preempt_send_user_signal``);
the job checkpoints at its episode end and is requeued. Records which job and run in a JSON file and
makes the requeued job eligible at once (Slurm holds a requeued job back ~2 minutes).

``verify``: after the grid, the preempted job's log and its MLflow run: the same run continued from its
checkpoint's frame, FINISHED, and every metric equal to an uninterrupted run of the same cell.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from mlflow.tracking import MlflowClient

SEEN_LINE = re.compile(r"stop seen at frame (\d+)")
STOP_LINE = re.compile(r"KILLED at (\d+)/(\d+) frames")
RESUME_LINE = re.compile(r"resuming MLflow run (\w+) from .* \(frame (\d+)\)")


def fail(message: str) -> None:
    print(f"cluster-smoke: FAILED: {message}", file=sys.stderr)
    sys.exit(1)


def slurm(*args: str) -> str:
    return subprocess.run(args, check=True, capture_output=True, text=True, timeout=60).stdout


def jobs() -> dict[str, dict[str, str]]:
    """Every job Slurm knows, by its shown id (``<array>_<task>`` for array tasks), as key=value fields."""
    out = {}
    for line in slurm("scontrol", "show", "job", "--oneliner").splitlines():
        fields = dict(re.findall(r"(\w+)=(\S*)", line))
        if "JobId" not in fields:
            continue
        shown = fields["JobId"]
        if fields.get("ArrayTaskId", "N/A") not in ("N/A", ""):
            shown = f"{fields['ArrayJobId']}_{fields['ArrayTaskId']}"
        out[shown] = fields
    return out


def training_runs(client: MlflowClient, experiment: str) -> list:
    found = client.get_experiment_by_name(experiment)
    if found is None:
        return []
    runs = client.search_runs([found.experiment_id])
    return [r for r in runs if r.data.tags.get("run_kind", "train") == "train"]


def past_frame(client: MlflowClient, run_id: str, frame: int) -> bool:
    """Has the run ended an episode at or after ``frame`` (its seed frames: from there a stop checkpoints)?"""
    return any(m.step >= frame for m in client.get_metric_history(run_id, "train/episode_reward"))


def wait_until(what: str, deadline: float, probe: Callable[[], Any]) -> Any:
    """Poll ``probe`` until it returns something truthy; fail naming ``what`` past the deadline."""
    while not (found := probe()):
        if time.time() > deadline:
            fail(f"timed out waiting for {what}")
        time.sleep(0.25)
    return found


def preempt(args: argparse.Namespace) -> None:
    client = MlflowClient(args.tracking_uri)
    deadline = time.time() + args.timeout_s

    def two_updating() -> dict | None:
        running = [r for r in training_runs(client, args.experiment) if r.info.status == "RUNNING"]
        ready = {r.info.run_id: r for r in running if past_frame(client, r.info.run_id, args.after_frame)}
        return ready if len(ready) >= 2 else None

    watched = wait_until(f"two grid runs past frame {args.after_frame}", deadline, two_updating)
    before = {job: f.get("Restarts", "0") for job, f in jobs().items()}
    signalled_at = time.time()
    urgent = slurm("sbatch", "--parsable", "-p", args.partition, "-c", "1", "--mem=100M", "-J", "urgent",
                   "-o", "/dev/null", "--wrap", "sleep 1").strip()  # fmt: skip
    print(f"cluster-smoke: submitted job {urgent} to partition {args.partition}; Slurm preempts a grid job")

    def requeued() -> str | None:
        return next((j for j, f in jobs().items() if f.get("Restarts", "0") != before.get(j, "0")), None)

    def killed() -> Any:
        return next((r for r in map(client.get_run, watched) if r.info.status == "KILLED"), None)

    job = wait_until("a grid job requeued by the preemption", deadline, requeued)
    run = wait_until(f"job {job}'s MLflow run to be marked KILLED", deadline, killed)
    # Slurm makes a requeued job eligible only ~2 min later (BeginTime); a cluster's queue would wait
    wait_until(f"job {job} back in the queue", deadline, lambda: jobs()[job].get("JobState") == "PENDING")
    slurm("scontrol", "update", f"jobid={job}", "StartTime=now")
    record = {
        "job": job,
        "run_id": run.info.run_id,
        "cell": {k: run.data.tags[k] for k in ("agent", "task", "seed")},
        "signal_to_requeue_s": round(time.time() - signalled_at, 1),
    }
    Path(args.out).write_text(json.dumps(record, indent=2) + "\n")
    print(f"cluster-smoke: job {job} (MLflow run {run.info.run_id}, {record['cell']}) preempted and requeued")


def metric_series(client: MlflowClient, run_id: str) -> dict[str, dict[int, float]]:
    """Every metric by frame, the last value logged at a frame winning; wall-clock rates left out."""
    run = client.get_run(run_id)
    series = {}
    for key in run.data.metrics:
        if key.startswith("perf/"):
            continue  # wall-clock rates differ between any two runs
        history = sorted(client.get_metric_history(run_id, key), key=lambda m: m.timestamp)
        series[key] = {m.step: m.value for m in history}
    return series


def mismatches(series: dict[str, dict[int, float]], ref: dict[str, dict[int, float]]) -> list[str]:
    """What differs: a metric or a frame only one side has, or a value beyond float32 round-off."""
    out = [f"{key}: only in one run" for key in sorted(set(series) ^ set(ref))]
    for key in sorted(set(series) & set(ref)):
        for step in sorted(series[key].keys() ^ ref[key].keys()):
            out.append(f"{key}@{step}: logged by one run only")
        for step in sorted(series[key].keys() & ref[key].keys()):
            a, b = series[key][step], ref[key][step]
            if abs(a - b) > 1e-9 + 1e-6 * abs(b):
                out.append(f"{key}@{step}: {a!r} != {b!r}")
    return out


def verify(args: argparse.Namespace) -> None:
    record = json.loads(Path(args.record).read_text())
    job, run_id = record["job"], record["run_id"]
    logs = sorted(Path(args.submitit_dir).glob(f"{job}/{job}_0_log.out"))
    if not logs:
        fail(f"no submitit log of job {job} under {args.submitit_dir}")
    text = logs[0].read_text()
    stops = STOP_LINE.findall(text)
    resumes = RESUME_LINE.findall(text)
    if not stops or not resumes:
        fail(f"job {job}'s log has {len(stops)} checkpointed stops and {len(resumes)} resumes: {logs[0]}")
    stopped_at, resumed_from = int(stops[0][0]), int(resumes[0][1])
    seen = SEEN_LINE.findall(text)
    if resumes[0][0] != run_id or stopped_at != resumed_from:
        fail(f"job {job} stopped at frame {stopped_at} of run {run_id}; resumed {resumes[0]}")
    client = MlflowClient(args.tracking_uri)
    run = client.get_run(run_id)
    if run.info.status != "FINISHED":
        fail(f"the preempted run {run_id} ended {run.info.status}")
    ref_runs = training_runs(client, args.reference_experiment)
    if len(ref_runs) != 1 or ref_runs[0].info.status != "FINISHED":
        fail(f"expected one FINISHED reference run in {args.reference_experiment!r}, found {len(ref_runs)}")
    diff = mismatches(metric_series(client, run_id), metric_series(client, ref_runs[0].info.run_id))
    n_values = sum(len(v) for v in metric_series(client, run_id).values())
    record.update(
        signal_seen_at_frame=int(seen[0]) if seen else None,
        stopped_at_frame=stopped_at,
        resumed_from_frame=resumed_from,
        num_train_frames=int(stops[0][1]),
        reference_run_id=ref_runs[0].info.run_id,
        metric_values_compared=n_values,
        mismatches=len(diff),
    )
    Path(args.record).write_text(json.dumps(record, indent=2) + "\n")
    print(
        f"cluster-smoke: job {job}: signal seen at frame {record['signal_seen_at_frame']}, "
        f"checkpointed at frame {stopped_at} (the episode end), resumed the same MLflow run from "
        f"frame {resumed_from}; {n_values} metric values against an uninterrupted run: {len(diff)} differ"
    )
    if diff:
        fail("the preempted run's metrics differ from the uninterrupted one's: " + "; ".join(diff[:10]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("preempt")
    p.add_argument("--tracking-uri", required=True)
    p.add_argument("--experiment", default="shiftnorm")
    p.add_argument("--after-frame", type=int, required=True, help="the grid's num_seed_frames")
    p.add_argument("--partition", default="urgent")
    p.add_argument("--out", required=True)
    p.add_argument("--timeout-s", type=float, default=300)
    v = sub.add_parser("verify")
    v.add_argument("--tracking-uri", required=True)
    v.add_argument("--record", required=True)
    v.add_argument("--submitit-dir", required=True)
    v.add_argument("--reference-experiment", required=True)
    args = parser.parse_args()
    preempt(args) if args.command == "preempt" else verify(args)


if __name__ == "__main__":
    main()
