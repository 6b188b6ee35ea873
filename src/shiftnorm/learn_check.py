"""The learning check (`shiftnorm-learn-check`, `make learn-check`): does the whole loop learn?

It trains each agent of ``conf/learn_check.yaml`` on each of its seeds with the real command
(``python -m shiftnorm.train``: env, replay, stream, module, MLflow), and the uniform random policy
(``agent=random``) on the same task and seeds. Each run's evaluation curve is read back from its MLflow
run and written as a CSV. A run scores the mean of its last ``score_last_evals`` evaluations. The
check passes when every run finished, at least ``min_passing_seeds`` (null: all) of each agent's runs
reach its threshold, every threshold is at least ``min_ratio_over_random`` times the random
policy's mean evaluation return on that seed, and above the return of the constant actions named by
``beat_constant_actions``. Exit 0 on pass, 1 on fail, 2 on bad arguments.

DrQ-v2 takes ~25 minutes a run on 2 CPU cores (bf16 on a CPU with native bf16), ShiftNorm ~16 at
its 20k frames (docs/learning-check.md). The check stays out of CI.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import OmegaConf

from shiftnorm.config.compose import CONF_DIR, compose_config
from shiftnorm.runtime.tracking import newest_run

EVAL_METRIC = "eval/episode_reward"
EXPERIMENT = "learn-check"  # the MLflow experiment of the check's runs, in <work>/mlflow.db


@dataclass
class RunResult:
    agent: str
    seed: int
    run_id: str
    status: str
    exit_code: int
    wall_s: float
    curve: list[tuple[int, float]]  # (env frame, mean evaluation return)

    @property
    def final_return(self) -> float | None:
        return self.curve[-1][1] if self.curve else None

    @property
    def mean_return(self) -> float | None:
        return float(np.mean([v for _, v in self.curve])) if self.curve else None

    def score(self, last_evals: int) -> float | None:
        """The mean of the last ``last_evals`` evaluation returns (one evaluation is a mean of a few
        episodes: a single one is noisy, docs/learning-check.md)."""
        return float(np.mean([v for _, v in self.curve[-last_evals:]])) if self.curve else None


def load_check_config(path: Path) -> dict[str, Any]:
    cfg = OmegaConf.to_container(OmegaConf.load(path), resolve=True)
    keys = ("preset", "task", "agents", "seeds", "baseline", "thresholds", "min_ratio_over_random")
    for key in (*keys, "beat_constant_actions"):
        if key not in cfg:
            raise ValueError(f"{path}: missing key {key!r}")
    if cfg["beat_constant_actions"] not in ("saturated", "best"):
        raise ValueError(
            f"{path}: beat_constant_actions={cfg['beat_constant_actions']!r} (allowed: saturated, best)"
        )
    cfg.setdefault("score_last_evals", 1)
    cfg.setdefault("min_passing_seeds", None)
    if not (isinstance(cfg["score_last_evals"], int) and cfg["score_last_evals"] >= 1):
        raise ValueError(f"{path}: score_last_evals={cfg['score_last_evals']!r} (allowed: an integer >= 1)")
    k = cfg["min_passing_seeds"]
    if k is not None and not (isinstance(k, int) and 1 <= k <= len(cfg["seeds"])):
        raise ValueError(
            f"{path}: min_passing_seeds={k!r} (allowed: null for every seed, or 1 to {len(cfg['seeds'])}, "
            "the number of seeds)"
        )
    missing = [a for a in cfg["agents"] if a not in cfg["thresholds"]]
    if missing:
        raise ValueError(f"{path}: thresholds has no value for {', '.join(missing)}")
    per_agent = cfg.setdefault("agent_overrides", {})
    unknown = [a for a in per_agent if a not in cfg["thresholds"]]
    if unknown:
        allowed = ", ".join(cfg["thresholds"])
        raise ValueError(f"{path}: agent_overrides names {', '.join(unknown)} (allowed: {allowed})")
    return cfg


def train_command(check: dict[str, Any], agent: str, seed: int, work: Path, extra: list[str]) -> list[str]:
    """The shiftnorm-train invocation of one run of the check (its Hydra overrides, in order)."""
    overrides = [
        f"preset={check['preset']}",
        f"task={check['task']}",
        f"agent={agent}",
        f"seed={seed}",
        "resume=never",
        f"mlflow.tracking_uri=sqlite:///{work.resolve()}/mlflow.db",
        f"mlflow.experiment_name={EXPERIMENT}",
    ]
    if agent != check["baseline"]:
        overrides += list(check.get("learner_overrides", []))
        overrides += list(check.get("agent_overrides", {}).get(agent, []))  # this agent's own budget
    return [sys.executable, "-m", "shiftnorm.train", *overrides, *extra]


def run_one(check: dict[str, Any], agent: str, seed: int, work: Path, extra: list[str]) -> RunResult:
    cmd = train_command(check, agent, seed, work, extra)
    # The check reads its runs back from its own store: a tracking URI in the environment, which
    # shiftnorm-train would prefer to mlflow.tracking_uri, would send them elsewhere.
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    env.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # no spin-waiting if something else shares the cores
    env.setdefault("MUJOCO_GL", "egl")
    log_path = work / f"{agent}-s{seed}.log"
    print(f"[learn-check] {agent} seed {seed}: {' '.join(cmd[3:])}", flush=True)
    start = time.monotonic()
    with log_path.open("w") as log_file:
        proc = subprocess.run(cmd, cwd=work, env=env, stdout=log_file, stderr=subprocess.STDOUT, check=False)
    wall = time.monotonic() - start
    run_id, status, curve = read_newest_run(work, f"{agent}-{check['task']}-s{seed}")
    print(
        f"[learn-check] {agent} seed {seed}: {status}, exit {proc.returncode}, {wall / 60:.1f} min, "
        f"final eval return {curve[-1][1] if curve else float('nan'):.1f} (log: {log_path})",
        flush=True,
    )
    return RunResult(agent, seed, run_id, status, proc.returncode, wall, curve)


def read_newest_run(work: Path, run_name: str) -> tuple[str, str, list[tuple[int, float]]]:
    """(run id, status, evaluation curve) of the newest MLflow run of this name in the check's store."""
    import mlflow

    uri = f"sqlite:///{work.resolve()}/mlflow.db"
    run = newest_run(uri, run_name, EXPERIMENT)
    if run is None:
        return "", "NOT_STARTED", []
    history = mlflow.MlflowClient(uri).get_metric_history(run.info.run_id, EVAL_METRIC)
    curve = sorted((int(m.step), float(m.value)) for m in history)
    return run.info.run_id, run.info.status, curve


def best_constant_action_return(task: str, seed: int, episodes: int, levels: int = 41) -> float:
    """The best mean return of a state-blind policy: one constant action a*1 for a on a grid of [-1, 1].

    A policy can score this without looking at the pixels (on cartpole_swingup a constant push
    swings the pole part-way: ~175 at a = +-0.4), so a threshold below it proves nothing. Physics
    only: with a constant action the pixels do not matter. The eval env's seed, as in training.
    """
    from dm_control import suite

    from shiftnorm.envs.dmc import split_task_name, to_actuator_range
    from shiftnorm.train import EVAL_SEED_OFFSET

    domain, task_name = split_task_name(task)
    env = suite.load(domain, task_name, task_kwargs={"random": seed + EVAL_SEED_OFFSET})
    spec = env.action_spec()
    best = float("-inf")
    for level in np.linspace(-1.0, 1.0, levels):
        action = to_actuator_range(np.full(spec.shape, level), spec.minimum, spec.maximum)
        total = 0.0
        for _ in range(episodes):
            ts = env.reset()
            while not ts.last():
                ts = env.step(action)
                total += ts.reward
        best = max(best, total / episodes)
    return best


def write_curve(result: RunResult, folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{result.agent}-s{result.seed}.csv"
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["frame", "eval_return"])
        writer.writerows((frame, f"{value:.3f}") for frame, value in result.curve)
    return path


def judge(check: dict[str, Any], results: list[RunResult], constant: dict[int, float]) -> list[str]:
    """The check's failures, one line each (empty: passed). ``constant``: seed -> the return of the
    constant actions every threshold must exceed (``beat_constant_actions``, see ``conclude``).
    The random policy does not learn, so its return is the mean over all its evaluations: the
    final one alone is a 3-episode mean that ranged 17-122 across one run (docs/learning-check.md).
    A learner's run scores the mean of its last ``score_last_evals`` evaluations; an agent passes when
    at least ``min_passing_seeds`` of its runs (null: all; at most the number judged) reach its
    threshold. A run that did not finish always fails the check."""
    failures = []
    random_mean = {r.seed: r.mean_return for r in results if r.agent == check["baseline"]}
    ratio = float(check["min_ratio_over_random"])
    last = int(check.get("score_last_evals", 1))
    scored = "final eval return" if last == 1 else f"mean of the last {last} eval returns"
    below: dict[str, list[str]] = {}
    judged: dict[str, int] = {}
    for r in results:
        if r.status != "FINISHED" or r.final_return is None:
            failures.append(
                f"{r.agent} seed {r.seed}: run {r.status} (exit {r.exit_code}), no final evaluation"
            )
            continue
        if r.agent == check["baseline"]:
            continue
        threshold = float(check["thresholds"][r.agent])
        base = random_mean.get(r.seed)
        if base is not None and threshold < ratio * max(base, 0.0):
            failures.append(
                f"{r.agent}: threshold {threshold:g} is below {ratio:g}x the random policy's mean "
                f"eval return {base:.1f} on seed {r.seed}; the check cannot tell learning from chance"
            )
        blind = constant.get(r.seed)
        if blind is not None and threshold <= blind:
            failures.append(
                f"{r.agent}: threshold {threshold:g} is not above {blind:.1f}, what a constant action "
                f"scores on seed {r.seed}; reaching it does not show a policy that looks at the pixels"
            )
        judged[r.agent] = judged.get(r.agent, 0) + 1
        score = r.score(last)
        if score < threshold:
            below.setdefault(r.agent, []).append(
                f"{r.agent} seed {r.seed}: {scored} {score:.1f} < threshold {threshold:g}"
            )
    k = check.get("min_passing_seeds")
    for agent, n in judged.items():
        need = n if k is None else min(int(k), n)
        reached = n - len(below.get(agent, []))
        if reached < need:
            failures += below[agent]
            if k is not None:
                failures.append(
                    f"{agent}: {reached} of {n} seeds reached its threshold; at least {need} must"
                )
    return failures


def summary_lines(check: dict[str, Any], results: list[RunResult]) -> list[str]:
    lines = [f"{'agent':<12}{'seed':>5}{'score':>14}{'threshold':>11}{'minutes':>9}  curve (frame: return)"]
    last = int(check.get("score_last_evals", 1))
    for r in results:
        baseline_mean = f"mean {r.mean_return:.1f}" if r.agent == check["baseline"] and r.curve else "-"
        threshold = check["thresholds"].get(r.agent, baseline_mean)  # the random policy: its mean
        score = "-" if r.final_return is None else f"{r.score(last):.1f}"
        points = ", ".join(f"{f // 1000}k: {v:.0f}" for f, v in r.curve)
        lines.append(f"{r.agent:<12}{r.seed:>5}{score:>14}{threshold!s:>11}{r.wall_s / 60:>9.1f}  {points}")
    return lines


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="shiftnorm-learn-check",
        description="Train each agent of the learning check on each seed, and the random policy, "
        "and check the final evaluation returns against conf/learn_check.yaml's thresholds.",
    )
    parser.add_argument("--config", type=Path, default=CONF_DIR / "learn_check.yaml")
    parser.add_argument("--agents", nargs="+", help="a subset of the config's agents (default: all)")
    parser.add_argument("--seeds", nargs="+", type=int, help="a subset of seeds (default: the config's)")
    parser.add_argument("--work", type=Path, default=Path("learn-check"), help="runs, logs and MLflow store")
    parser.add_argument("--curves", type=Path, help="where the CSV curves go (default: <work>/curves)")
    parser.add_argument(
        "--no-train",
        action="store_true",
        help="judge the newest runs already in <work>'s MLflow store (e.g. after editing a threshold)",
    )
    parser.add_argument("overrides", nargs="*", help="extra Hydra overrides for every run (deviations)")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    try:
        check = load_check_config(args.config)
    except (OSError, ValueError) as exc:
        print(f"shiftnorm-learn-check: {exc}", file=sys.stderr)
        sys.exit(2)
    agents = args.agents or list(check["agents"])
    unknown = [a for a in agents if a not in check["thresholds"]]
    if unknown:
        allowed = ", ".join(check["thresholds"])
        print(
            f"shiftnorm-learn-check: --agents {' '.join(unknown)}: no threshold (allowed: {allowed})",
            file=sys.stderr,
        )
        sys.exit(2)
    seeds = args.seeds or list(check["seeds"])
    args.work.mkdir(parents=True, exist_ok=True)
    curves = args.curves or args.work / "curves"
    results = []
    for agent in [check["baseline"], *agents]:
        for seed in seeds:
            if args.no_train:
                run_id, status, curve = read_newest_run(args.work, f"{agent}-{check['task']}-s{seed}")
                result = RunResult(agent, seed, run_id, status, 0, 0.0, curve)
            else:
                result = run_one(check, agent, seed, args.work, args.overrides)
            write_curve(result, curves)
            results.append(result)
    conclude(check, results, seeds, args.work, curves, args.overrides)


def conclude(
    check: dict[str, Any],
    results: list[RunResult],
    seeds: list[int],
    work: Path,
    curves: Path,
    overrides: list[str],
) -> None:
    """Judge the runs against the thresholds, the random policy and the constant actions; print, write
    <work>/learn-check.json and exit 1 on a failure."""
    episodes = int(compose_config([f"preset={check['preset']}", *overrides]).num_eval_episodes)
    constant_best = {seed: best_constant_action_return(check["task"], seed, episodes) for seed in seeds}
    saturated = {seed: best_constant_action_return(check["task"], seed, episodes, levels=2) for seed in seeds}
    must_beat = saturated if check["beat_constant_actions"] == "saturated" else constant_best
    failures = judge(check, results, must_beat)
    lines = summary_lines(check, results)
    lines += [
        f"seed {seed}: constant action +-1 (the saturated push) {saturated[seed]:.1f}, "
        f"best constant action {constant_best[seed]:.1f}"
        for seed in seeds
    ]
    report = {
        "passed": not failures,
        "failures": failures,
        "beat_constant_actions": check["beat_constant_actions"],
        "saturated_push_return": saturated,
        "best_constant_action_return": constant_best,
        "score_last_evals": int(check.get("score_last_evals", 1)),
        "min_passing_seeds": check.get("min_passing_seeds"),
        "runs": [{**asdict(r), "score": r.score(int(check.get("score_last_evals", 1)))} for r in results],
    }
    (work / "learn-check.json").write_text(json.dumps(report, indent=2))
    print("\n".join(lines))
    if failures:
        print("LEARNING CHECK FAILED:\n  " + "\n  ".join(failures))
        sys.exit(1)
    print(f"learning check passed ({len(results)} runs; curves in {curves})")


if __name__ == "__main__":
    main()
