"""How often the learning check's "at least k of n seeds pass" fails a healthy build.

A healthy build's seed (with its rounding: precision, threads, kernels) passes its threshold or not,
and the measured outcomes are bimodal (docs/learning-check.md): each seed is a draw with an unknown
pass rate p. From ``passed`` of ``runs`` recorded healthy runs, p has the posterior Beta(passed + 1,
failed + 1) under a uniform prior, so the number of the n seeds that pass is beta-binomial; the
check's failure rate for a healthy build is P(fewer than k pass). Using the posterior, not the point
estimate, keeps three passes of three from reading as "never fails".
"""

from __future__ import annotations

from math import comb, exp, lgamma
from pathlib import Path
from typing import Any

RECORD_PRECISIONS = ("32-true", "bf16-mixed", "16-mixed")  # trainer.precision as a run logs it


def _log_beta(a: float, b: float) -> float:
    return lgamma(a) + lgamma(b) - lgamma(a + b)


def passing_seeds_distribution(n: int, passed: int, runs: int) -> list[float]:
    """P(i of n new seeds pass), i = 0..n, given ``passed`` passes in ``runs`` recorded healthy runs."""
    if not 0 <= passed <= runs:
        raise ValueError(f"passed={passed} of runs={runs}: need 0 <= passed <= runs")
    a, b = passed + 1, runs - passed + 1
    return [comb(n, i) * exp(_log_beta(i + a, n - i + b) - _log_beta(a, b)) for i in range(n + 1)]


def healthy_failure_rate(n: int, k: int, passed: int, runs: int) -> float:
    """P(fewer than k of n seeds pass) for a healthy build, from ``passed`` of ``runs`` recorded runs."""
    return sum(passing_seeds_distribution(n, passed, runs)[:k])


def largest_k_within(n: int, passed: int, runs: int, max_failure_rate: float) -> int | None:
    """The strictest k (most seeds required) whose healthy failure rate is at most ``max_failure_rate``;
    None when even k = 1 fails a healthy build more often than that."""
    fitting = [k for k in range(1, n + 1) if healthy_failure_rate(n, k, passed, runs) <= max_failure_rate]
    return max(fitting) if fitting else None


def seed_rule_lines(check: dict, precisions: dict[str, set[str]] | None = None) -> list[str]:
    """One line per agent and precision: the check's k of n and how often it fails a healthy build.

    ``recorded_runs`` holds each agent's record per ``trainer.precision``: a seed's outcome depends on
    its rounding, and the records differ (fp32 and bf16 on the same CPU, docs/learning-check.md), so
    pooling them would state one rate for two different checks. ``precisions``: agent -> the
    precisions of the runs judged now (from their MLflow params; an empty set: none logged one, so
    every recorded one); an agent not in it is not stated (a controls-only invocation judges no
    learner). ``precisions`` absent: every agent and every recorded precision."""
    n = len(check["seeds"])
    k = n if check.get("min_passing_seeds") is None else int(check["min_passing_seeds"])
    limit = float(check["max_healthy_failure_rate"])  # its default is set where the config is loaded
    within = f"within {limit:.0%}"
    lines = []
    records = check["recorded_runs"]
    for agent in (a for a in check.get("agents", records) if a in records):
        if precisions is not None and agent not in precisions:
            continue
        judged = (precisions[agent] if precisions is not None else None) or set(records[agent])
        for precision in sorted(judged):
            head = f"{agent} in {precision}: at least {k} of {n} seeds must pass;"
            if precision not in records[agent]:
                lines.append(
                    f"{head} no healthy run is recorded in {precision}: how often that fails a healthy "
                    "build is unknown"
                )
                continue
            passed, runs = records[agent][precision]["passed"], records[agent][precision]["runs"]
            rate = healthy_failure_rate(n, k, passed, runs)
            best = largest_k_within(n, passed, runs, limit)
            strictest = f"the strictest k {within}: {best}" if best else f"no k of {n} is {within}"
            tail = (
                "" if rate <= limit else f"; NOT {within}: in {precision} a fail says little about the build"
            )
            lines.append(
                f"{head} a healthy build fails that an estimated {rate:.1%} of the time ({passed} of "
                f"{runs} recorded healthy runs in {precision} passed; {strictest}){tail}"
            )
    return lines


def check_recorded_runs(cfg: dict[str, Any], path: Path) -> None:
    """The check config's ``recorded_runs`` (and ``max_healthy_failure_rate``): per agent and
    trainer.precision, how many of the healthy runs recorded at this budget passed; ValueError names
    the bad key."""
    from shiftnorm.config.compose import CONF_DIR

    rate = cfg.setdefault("max_healthy_failure_rate", 0.05)
    if not (isinstance(rate, (int, float)) and 0 < rate < 1):
        raise ValueError(f"{path}: max_healthy_failure_rate={rate!r} (allowed: a number between 0 and 1)")
    agents = sorted(p.stem for p in (CONF_DIR / "agent").glob("*.yaml"))
    for agent, by_precision in cfg.setdefault("recorded_runs", {}).items():
        if agent not in agents:
            raise ValueError(
                f"{path}: recorded_runs names {agent!r} (allowed: the agent configs, {', '.join(agents)})"
            )
        if not isinstance(by_precision, dict) or not by_precision:
            raise ValueError(
                f"{path}: recorded_runs.{agent}={by_precision!r} (allowed: a trainer.precision for each "
                f"record, {', '.join(RECORD_PRECISIONS)}: {{passed: P, runs: R}})"
            )
        for precision, record in by_precision.items():
            where = f"recorded_runs.{agent}.{precision}"
            if precision not in RECORD_PRECISIONS:
                raise ValueError(
                    f"{path}: {where}: not a trainer.precision (allowed: {', '.join(RECORD_PRECISIONS)})"
                )
            passed, runs = (record or {}).get("passed"), (record or {}).get("runs")
            if not (isinstance(passed, int) and isinstance(runs, int) and 0 <= passed <= runs):
                raise ValueError(f"{path}: {where}={record!r} (allowed: {{passed: P, runs: R}}, 0 <= P <= R)")
