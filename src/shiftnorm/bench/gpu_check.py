"""The one JSON of ``scripts/gpu_check.sh``: its checks, the benchmark and each training run's progress.

``python -m shiftnorm.bench.gpu_check --work W --out gpu-check.json`` reads ``W/checks.json`` and
``W/bench.json`` (each optional: a phase that failed or ran out of time left none) and the newest
MLflow run of each agent in its own store, ``W/<agent>/mlflow.db``. A run is judged by what it
logged, not by its exit code: a run stopped at the script's deadline keeps its curve so far, marked
``"completed": false``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from shiftnorm.learn_check_store import EVAL_METRIC

FPS_METRIC = "perf/fps"  # collection frames/s, averaged over each logging interval


def run_progress(store: Path, run_name: str, target_frames: int) -> dict[str, Any]:
    """Frames reached, frames/s and the evaluation curve of the newest run named ``run_name``."""
    import mlflow

    from shiftnorm.runtime.tracking import newest_run

    uri = f"sqlite:///{store.resolve()}"
    run = newest_run(uri, run_name)
    if run is None:
        return {"run_name": run_name, "status": "NOT_STARTED", "completed": False}
    client = mlflow.MlflowClient(uri)
    histories = {key: client.get_metric_history(run.info.run_id, key) for key in run.data.metrics}
    frames = max((int(m.step) for history in histories.values() for m in history), default=0)
    end_ms = run.info.end_time or int(time.time() * 1000)  # a run killed hard has no end time
    wall_s = max((end_ms - run.info.start_time) / 1000.0, 1e-9)
    collect_fps = [m.value for m in histories.get(FPS_METRIC, [])]
    curve = sorted((int(m.step), float(m.value)) for m in histories.get(EVAL_METRIC, []))
    return {
        "run_name": run_name,
        "run_id": run.info.run_id,
        "status": run.info.status,
        "target_frames": target_frames,
        "frames_reached": frames,
        "completed": frames >= target_frames,
        "wall_s": round(wall_s, 1),
        # frames over the whole run's wall time: start-up, compilation and evaluation included
        "frames_per_s": round(frames / wall_s, 2),
        "collect_frames_per_s_mean": round(sum(collect_fps) / len(collect_fps), 2) if collect_fps else None,
        "eval_curve": [[frame, round(value, 3)] for frame, value in curve],
    }


def read_json(path: Path) -> Any:
    """The JSON at ``path``, or a note saying why there is none."""
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        return {"missing": f"{path.name} was not written (the phase failed or ran out of time)"}
    except json.JSONDecodeError as exc:
        return {"missing": f"{path.name} is not JSON: {exc}"}


def summary(work: Path, agents: list[str], task: str, seed: int, target_frames: int) -> dict[str, Any]:
    runs = {
        agent: run_progress(work / agent / "mlflow.db", f"{agent}-{task}-s{seed}", target_frames)
        if (work / agent / "mlflow.db").is_file()
        else {"run_name": f"{agent}-{task}-s{seed}", "status": "NOT_STARTED", "completed": False}
        for agent in agents
    }
    return {"checks": read_json(work / "checks.json"), "bench": read_json(work / "bench.json"), "runs": runs}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(
        prog="python -m shiftnorm.bench.gpu_check", description=__doc__.splitlines()[0]
    )
    p.add_argument("--work", type=Path, required=True, help="the folder gpu_check.sh worked in")
    p.add_argument("--out", type=Path, required=True, help="where the JSON goes")
    p.add_argument("--agents", default="drqv2,shiftnorm")
    p.add_argument("--task", default="cartpole_swingup")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--target-frames", type=int, required=True, help="env frames each run was asked for")
    p.add_argument("--info", action="append", default=[], help="KEY=VALUE recorded as is (repeatable)")
    args = p.parse_args(argv)
    bad = [item for item in args.info if "=" not in item]
    if bad:
        p.error(f"--info {bad[0]!r}: expected KEY=VALUE")
    agents = [a for a in args.agents.split(",") if a]
    result = summary(args.work, agents, args.task, args.seed, args.target_frames)
    result["info"] = dict(item.split("=", 1) for item in args.info)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    for agent, run in result["runs"].items():
        frames = f"{run.get('frames_reached', 0)}/{args.target_frames} frames"
        print(
            f"[gpu-check] {agent}: {run['status']}, {frames}, {run.get('frames_per_s', 0)} frames/s, "
            f"eval {run.get('eval_curve', [])}"
        )
    print(f"[gpu-check] wrote {args.out}")


if __name__ == "__main__":
    main()
