"""The learning check (`shiftnorm-learn-check`, `make learn-check`): does the whole loop learn?

It trains each agent of ``conf/learn_check.yaml`` on each of its seeds with the real command
(``python -m shiftnorm.train``: env, replay, stream, module, MLflow), the uniform random policy
(``agent=random``) on the same task and seeds, and the negative controls (broken builds,
``shiftnorm.learn_check_controls``). Each run's evaluation curve is read back from its MLflow run and
written as a CSV. A run scores the mean of its last ``score_last_evals`` evaluations. The check
passes when every run finished, at least ``min_passing_seeds`` (null: all) of each agent's runs reach
its threshold, every threshold is at least ``min_ratio_over_random`` times the random policy's mean
evaluation return on that seed and above the return of the constant actions named by
``beat_constant_actions``, every run that reaches its threshold passes the order test (its final
weights beat their own actions replayed in a random order, ``shiftnorm.learn_check_order``), and no
control reaches its agent's threshold (``shiftnorm.learn_check_judge``).
Exit 0 on pass, 1 on fail, 2 on bad arguments.

DrQ-v2 took ~25 minutes a run on 2 CPU cores (bf16 on a CPU with native bf16), ShiftNorm ~16 at
its 20k frames (docs/learning-check.md). The check stays out of CI.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

from omegaconf import OmegaConf

from shiftnorm.config.compose import CONF_DIR, compose_config
from shiftnorm.learn_check_baselines import best_constant_action_return, saturated_push_return
from shiftnorm.learn_check_controls import build_control_tree, check_controls, control_env, control_run_name
from shiftnorm.learn_check_judge import RunResult, judge, paired_differences, summary_lines
from shiftnorm.learn_check_order import with_order_test
from shiftnorm.learn_check_rates import check_recorded_runs, seed_rule_lines
from shiftnorm.learn_check_store import EXPERIMENT, read_newest_run, write_curve
from shiftnorm.runtime.tracking import git_commit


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
    gain = cfg.setdefault("min_gain_over_shuffled_order", None)
    if gain is not None and (isinstance(gain, bool) or not isinstance(gain, (int, float)) or gain < 0):
        raise ValueError(
            f"{path}: min_gain_over_shuffled_order={gain!r} "
            "(allowed: null for no order test, or a number >= 0)"
        )
    check_recorded_runs(cfg, path)
    missing = [a for a in cfg["agents"] if a not in cfg["thresholds"]]
    if missing:
        raise ValueError(f"{path}: thresholds has no value for {', '.join(missing)}")
    check_controls(cfg, path)
    per_agent = cfg.setdefault("agent_overrides", {})
    unknown = [a for a in per_agent if a not in cfg["thresholds"]]
    if unknown:
        allowed = ", ".join(cfg["thresholds"])
        raise ValueError(f"{path}: agent_overrides names {', '.join(unknown)} (allowed: {allowed})")
    return cfg


def train_command(
    check: dict[str, Any], agent: str, seed: int, work: Path, extra: list[str], control: str | None = None
) -> list[str]:
    """The shiftnorm-train invocation of one run of the check (its Hydra overrides, in order). A
    control runs its agent's command under its own run name."""
    overrides = [
        f"preset={check['preset']}",
        f"task={check['task']}",
        f"agent={agent}",
        f"seed={seed}",
        "resume=never",
        f"mlflow.tracking_uri=sqlite:///{work.resolve()}/mlflow.db",
        f"mlflow.experiment_name={EXPERIMENT}",
    ]
    if control is not None:
        overrides.append(f"run_name={control_run_name(control, check['task'], seed)}")
    if agent != check["baseline"]:
        overrides += list(check.get("learner_overrides", []))
        overrides += list(check.get("agent_overrides", {}).get(agent, []))  # this agent's own budget
    return [sys.executable, "-m", "shiftnorm.train", *overrides, *extra]


def run_name(check: dict[str, Any], name: str, seed: int) -> str:
    """The MLflow run name of the check's run ``name`` (an agent, the baseline or a control) on ``seed``."""
    if name in check["controls"]:
        return control_run_name(name, check["task"], seed)
    return f"{name}-{check['task']}-s{seed}"


def run_one(
    check: dict[str, Any], name: str, seed: int, work: Path, extra: list[str], tree: Path | None = None
) -> RunResult:
    """Train the check's run ``name`` (an agent, the baseline, or a control whose patched copy of the
    package is ``tree``) on ``seed`` and read its curve back."""
    control = check["controls"].get(name)
    agent = control["agent"] if control else name
    cmd = train_command(check, agent, seed, work, extra, name if control else None)
    # The check reads its runs back from its own store: a tracking URI in the environment, which
    # shiftnorm-train would prefer to mlflow.tracking_uri, would send them elsewhere.
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    env.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # no spin-waiting if something else shares the cores
    env.setdefault("MUJOCO_GL", "egl")
    if control:
        env = control_env(env, name, tree, git_commit(Path(__file__).resolve().parent))
    log_path = work / f"{name}-s{seed}.log"
    print(f"[learn-check] {name} seed {seed}: {' '.join(cmd[3:])}", flush=True)
    start = time.monotonic()
    with log_path.open("w") as log_file:
        proc = subprocess.run(cmd, cwd=work, env=env, stdout=log_file, stderr=subprocess.STDOUT, check=False)
    wall = time.monotonic() - start
    run = read_newest_run([work], run_name(check, name, seed))
    print(
        f"[learn-check] {name} seed {seed}: {run.status}, exit {proc.returncode}, {wall / 60:.1f} min, "
        f"final eval return {run.curve[-1][1] if run.curve else float('nan'):.1f} (log: {log_path})",
        flush=True,
    )
    return run.as_result(name, seed, agent if control else None, proc.returncode, wall)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="shiftnorm-learn-check",
        description="Train each agent of the learning check on each seed, the random policy and the "
        "broken-build controls, and judge the evaluation returns against conf/learn_check.yaml.",
    )
    parser.add_argument("--config", type=Path, default=CONF_DIR / "learn_check.yaml")
    parser.add_argument(
        "--agents",
        nargs="*",
        help="only these agents (the random policy by its name, random); with --agents or --controls, "
        "only what they name runs (default: the random policy, every agent and every control)",
    )
    parser.add_argument("--controls", nargs="*", help="only these controls (default: see --agents)")
    parser.add_argument("--seeds", nargs="+", type=int, help="a subset of seeds (default: the config's)")
    parser.add_argument("--work", type=Path, default=Path("learn-check"), help="runs, logs and MLflow store")
    parser.add_argument("--curves", type=Path, help="where the CSV curves go (default: <work>/curves)")
    parser.add_argument(
        "--no-train",
        action="store_true",
        help="judge the newest runs already in <work>'s MLflow store (e.g. after editing a threshold, or "
        "to judge together runs made one agent or control at a time)",
    )
    parser.add_argument(
        "--also-from",
        action="append",
        type=Path,
        default=[],
        metavar="WORK",
        help="with --no-train: also read this work folder's store (repeat for more); each run is the "
        "newest of its name across all of them (e.g. seeds trained in separate folders)",
    )
    parser.add_argument("overrides", nargs="*", help="extra Hydra overrides for every run (deviations)")
    return parser.parse_args(argv)


def _refuse(message: str) -> None:
    print(f"shiftnorm-learn-check: {message}", file=sys.stderr)
    sys.exit(2)


def planned_runs(check: dict[str, Any], args: argparse.Namespace) -> list[tuple[str, int]]:
    """(name, seed) of every run this invocation trains or judges, the baseline first: everything when
    neither --agents nor --controls is given, else only what they name."""
    everything = args.agents is None and args.controls is None
    agents = list(check["agents"]) if everything else list(args.agents or [])
    controls = list(check["controls"]) if everything else list(args.controls or [])
    unknown = [a for a in agents if a not in check["thresholds"] and a != check["baseline"]]
    if unknown:
        allowed = ", ".join([*check["thresholds"], check["baseline"]])
        _refuse(f"--agents {' '.join(unknown)}: no threshold (allowed: {allowed})")
    unknown = [c for c in controls if c not in check["controls"]]
    if unknown:
        _refuse(f"--controls {' '.join(unknown)}: no such control (allowed: {', '.join(check['controls'])})")
    seeds = args.seeds or list(check["seeds"])
    control_seeds = args.seeds or list(check["control_seeds"])
    learners = [a for a in agents if a != check["baseline"]]
    baseline_seeds = sorted(
        set(seeds if (learners or check["baseline"] in agents) else [])
        | set(control_seeds if controls else [])
    )
    runs = [(check["baseline"], seed) for seed in baseline_seeds]
    runs += [(agent, seed) for agent in learners for seed in seeds]
    runs += [(control, seed) for control in controls for seed in control_seeds]
    return runs


def judges_everything(check: dict[str, Any], runs: list[tuple[str, int]]) -> bool:
    """Whether ``runs`` hold every run of the check (each agent, control and the random policy on
    each of its seeds): only then is no failure the check's pass."""
    everything = planned_runs(check, argparse.Namespace(agents=None, controls=None, seeds=None))
    return set(everything) <= set(runs)


def reuses_baseline(check: dict[str, Any], args: argparse.Namespace) -> bool:
    """Whether a finished random-policy run already in the store stands for this invocation's: the
    random policy does not learn, so when the check runs one agent or control at a time, its run of a
    seed serves every later invocation. A full check, or one that names it, runs it afresh."""
    full = args.agents is None and args.controls is None
    return not full and check["baseline"] not in (args.agents or [])


def read_result(check: dict[str, Any], works: list[Path], name: str, seed: int) -> RunResult:
    """The newest run of ``name`` on ``seed`` in the check's stores, as a result (not trained now)."""
    control = check["controls"].get(name)
    run = read_newest_run(works, run_name(check, name, seed))
    return run.as_result(name, seed, control["agent"] if control else None)


def judged_stores(args: argparse.Namespace) -> list[Path]:
    """The work folders whose stores --no-train reads: --work (if it has one) and every --also-from,
    each of which must hold a check's store."""
    if args.also_from and not args.no_train:
        _refuse("--also-from: only with --no-train (runs train into --work alone)")
    for folder in args.also_from:
        store = folder / "mlflow.db"
        if not store.is_file():
            _refuse(f"--also-from {folder}: no MLflow store {store} (allowed: a check's --work)")
    return [w for w in [args.work, *args.also_from] if (w / "mlflow.db").is_file()]


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    try:
        check = load_check_config(args.config)
    except (OSError, ValueError) as exc:
        _refuse(str(exc))
    runs = planned_runs(check, args)
    if not runs:
        _refuse("--agents and --controls name no run")
    stores = judged_stores(args)
    trees: dict[str, Path] = {}
    if not args.no_train:
        args.work.mkdir(parents=True, exist_ok=True)
        try:  # every control's patch applies before anything trains
            for name in dict.fromkeys(n for n, _ in runs if n in check["controls"]):
                trees[name] = build_control_tree(name, check["controls"][name], args.work)
        except ValueError as exc:
            _refuse(str(exc))
    curves = args.curves or args.work / "curves"
    reuse_baseline = reuses_baseline(check, args)
    results = []
    for name, seed in runs:
        if args.no_train:
            result = read_result(check, stores, name, seed)
        elif name == check["baseline"] and reuse_baseline:
            result = read_result(check, [args.work], name, seed)
            if result.status != "FINISHED":
                result = run_one(check, name, seed, args.work, args.overrides)
        else:
            result = run_one(check, name, seed, args.work, args.overrides, trees.get(name))
        write_curve(result, curves)
        results.append(result)
    works = [args.work, *args.also_from] if args.no_train else [args.work]
    seeds = sorted({seed for _, seed in runs})
    conclude(check, results, seeds, works, curves, args.overrides, judges_everything(check, runs))


def conclude(
    check: dict[str, Any],
    results: list[RunResult],
    seeds: list[int],
    works: list[Path],
    curves: Path,
    overrides: list[str],
    complete: bool,
) -> None:
    """Judge the runs against the thresholds, the random policy, the constant actions and the order
    test; print, write <works[0]>/learn-check.json and exit 1 on a failure. ``complete``: the runs
    are every agent, control and seed of the config; otherwise (one agent or control at a time) no
    failure is not a pass of the check, and the report's ``passed`` stays false."""
    work = works[0]
    episodes = int(compose_config([f"preset={check['preset']}", *overrides]).num_eval_episodes)
    results = [with_order_test(check, r, works, episodes) for r in results]
    constant_best = {seed: best_constant_action_return(check["task"], seed, episodes) for seed in seeds}
    saturated = {seed: saturated_push_return(check["task"], seed, episodes) for seed in seeds}
    must_beat = saturated if check["beat_constant_actions"] == "saturated" else constant_best
    failures = judge(check, results, must_beat)
    paired = paired_differences(check, results)
    lines = summary_lines(check, results)
    lines += [
        f"{pair} (score, same seeds): " + ", ".join(f"seed {seed} {d:+.1f}" for seed, d in diffs.items())
        for pair, diffs in paired.items()
        if diffs
    ]
    judged: dict[str, set[str]] = {}  # each learner judged now: its runs' precisions
    for r in results:
        if r.control_of is None and r.agent != check["baseline"]:
            judged.setdefault(r.agent, set()).update({r.precision} - {""})
    rules = seed_rule_lines(check, judged)
    lines += rules
    lines += [
        f"seed {seed}: constant action +-1 (the saturated push) {saturated[seed]:.1f}, "
        f"best constant action {constant_best[seed]:.1f}"
        for seed in seeds
    ]
    report = {
        "passed": not failures and complete,
        "complete": complete,
        "failures": failures,
        "beat_constant_actions": check["beat_constant_actions"],
        "saturated_push_return": saturated,
        "best_constant_action_return": constant_best,
        "score_last_evals": int(check.get("score_last_evals", 1)),
        "min_passing_seeds": check.get("min_passing_seeds"),
        "seed_rule": rules,
        "paired_differences": paired,
        "min_gain_over_shuffled_order": check.get("min_gain_over_shuffled_order"),
        "runs": [
            {**asdict(r), "score": r.score(int(check.get("score_last_evals", 1))), "order_gain": r.order_gain}
            for r in results
        ],
    }
    (work / "learn-check.json").write_text(json.dumps(report, indent=2))
    print("\n".join(lines))
    if failures:
        print("LEARNING CHECK FAILED:\n  " + "\n  ".join(failures))
        sys.exit(1)
    if complete:
        print(f"learning check passed ({len(results)} runs; curves in {curves})")
    else:
        print(
            f"no failure in the {len(results)} runs judged (curves in {curves}); not the check's verdict, "
            "which judges every agent, control and seed: shiftnorm-learn-check --no-train"
        )


if __name__ == "__main__":
    main()
