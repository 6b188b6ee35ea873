"""The learning check's verdict: how a run scores, what fails the check, the paired differences and
the summary table (``shiftnorm-learn-check``, ``shiftnorm.learn_check``; docs/learning-check.md)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass
class RunResult:
    agent: str
    seed: int
    run_id: str
    status: str
    exit_code: int
    wall_s: float
    curve: list[tuple[int, float]]  # (env frame, mean evaluation return)
    control_of: str | None = None  # a control's run: the agent whose build it breaks (learn_check_controls)
    precision: str = ""  # trainer.precision as the run logged it ("": not read, or no run)
    threads: str = ""  # torch's intra-op threads as the run logged them ("": not logged)
    # the order test of its final weights (shiftnorm.learn_check_order; None: not run)
    closed_loop_return: float | None = None
    shuffled_return: float | None = None

    @property
    def order_gain(self) -> float | None:
        if self.closed_loop_return is None or self.shuffled_return is None:
            return None
        return self.closed_loop_return - self.shuffled_return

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
        if r.control_of is not None:
            failures += _judge_control(check, r, last, scored)
            continue
        if r.status != "FINISHED" or r.final_return is None:
            failures.append(
                f"{r.agent} seed {r.seed}: run {r.status} (exit {r.exit_code}), no final evaluation"
            )
            continue
        if r.agent == check["baseline"]:
            continue
        threshold = float(check["thresholds"][r.agent])
        failures += _threshold_failures(r, threshold, ratio, random_mean.get(r.seed), constant.get(r.seed))
        judged[r.agent] = judged.get(r.agent, 0) + 1
        score = r.score(last)
        if score < threshold:
            below.setdefault(r.agent, []).append(
                f"{r.agent} seed {r.seed}: {scored} {score:.1f} < threshold {threshold:g}"
            )
        elif (order_line := _order_failure(check, r)) is not None:
            below.setdefault(r.agent, []).append(order_line)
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


def _threshold_failures(
    r: RunResult, threshold: float, ratio: float, random_mean: float | None, constant: float | None
) -> list[str]:
    """What is wrong with the threshold itself on ``r``'s seed: reachable by chance or without pixels."""
    failures = []
    if random_mean is not None and threshold < ratio * max(random_mean, 0.0):
        failures.append(
            f"{r.agent}: threshold {threshold:g} is below {ratio:g}x the random policy's mean "
            f"eval return {random_mean:.1f} on seed {r.seed}; the check cannot tell learning from chance"
        )
    if constant is not None and threshold <= constant:
        failures.append(
            f"{r.agent}: threshold {threshold:g} is not above {constant:.1f}, what a constant action "
            f"scores on seed {r.seed}; reaching it does not show a policy that looks at the pixels"
        )
    return failures


def _judge_control(check: dict[str, Any], r: RunResult, last: int, scored: str) -> list[str]:
    """A control must not reach its agent's threshold. A run that failed (a NaN loss) is caught; one
    that was never run or did not end leaves the check without its control."""
    if r.status == "FAILED":
        return []
    if r.status != "FINISHED" or r.final_return is None:
        return [f"control {r.agent} seed {r.seed}: run {r.status} (exit {r.exit_code}), no final evaluation"]
    threshold = float(check["thresholds"][r.control_of])
    score = r.score(last)
    if score < threshold:
        return []
    if r.order_gain is not None and _order_failure(check, r) is not None:
        return []  # it reached the threshold, but not by acting on its pixels
    return [
        f"control {r.agent} seed {r.seed}: {scored} {score:.1f} >= {r.control_of}'s threshold {threshold:g}; "
        "the check cannot tell this broken build from a healthy one"
    ]


def _order_failure(check: dict[str, Any], r: RunResult) -> str | None:
    """Why a run that reached its threshold still fails the order test (None: it passes, or the
    check has none): its closed-loop return must beat its own actions in a random order by
    ``min_gain_over_shuffled_order`` (shiftnorm.learn_check_order)."""
    need = check.get("min_gain_over_shuffled_order")
    if need is None:
        return None
    if r.order_gain is None:
        return f"{r.agent} seed {r.seed}: no order test (no final.ckpt of run {r.run_id or '-'} found)"
    if r.order_gain >= float(need):
        return None
    return (
        f"{r.agent} seed {r.seed}: its own actions in a random order score {r.shuffled_return:.1f}, "
        f"{r.order_gain:.1f} below its closed loop's {r.closed_loop_return:.1f} (at least {need:g} "
        "needed): not shown to act on its pixels"
    )


def paired_differences(check: dict[str, Any], results: list[RunResult]) -> dict[str, dict[int, float]]:
    """Each learner after the first minus the first (DrQ-v2), seed by seed, in score: the same seeds,
    so the seed's luck cancels. Keys: ``"<agent> - <first>"``."""
    last = int(check.get("score_last_evals", 1))
    scores = {
        (r.agent, r.seed): r.score(last)
        for r in results
        if r.control_of is None and r.agent in check["agents"] and r.status == "FINISHED" and r.curve
    }
    first, *others = check["agents"]
    return {
        f"{other} - {first}": {
            seed: round(scores[(other, seed)] - scores[(first, seed)], 1)
            for (agent, seed) in scores
            if agent == other and (first, seed) in scores
        }
        for other in others
    }


def summary_lines(check: dict[str, Any], results: list[RunResult]) -> list[str]:
    # the name column fits the longest name (a control's, e.g. reward_shuffle, overflowed 12)
    width = max([12] + [len(r.agent) + 1 for r in results])
    lines = [
        f"{'agent':<{width}}{'seed':>5}{'score':>14}{'threshold':>11}{'minutes':>9}  "
        f"{'precision, threads':<20}{'order gain':<12}curve (frame: return)"
    ]
    last = int(check.get("score_last_evals", 1))
    for r in results:
        baseline_mean = f"mean {r.mean_return:.1f}" if r.agent == check["baseline"] and r.curve else "-"
        # the random policy: its mean; a control: its agent's threshold
        threshold = check["thresholds"].get(r.control_of or r.agent, baseline_mean)
        score = "-" if r.final_return is None else f"{r.score(last):.1f}"
        points = ", ".join(f"{f // 1000}k: {v:.0f}" for f, v in r.curve)
        mode = f"{r.precision or '-'}, {r.threads or '?'}"
        gain = "-" if r.order_gain is None else f"{r.order_gain:+.1f}"  # shiftnorm.learn_check_order
        lines.append(
            f"{r.agent:<{width}}{r.seed:>5}{score:>14}{threshold!s:>11}{r.wall_s / 60:>9.1f}  {mode:<20}"
            f"{gain:<12}{points}"
        )
    return lines
