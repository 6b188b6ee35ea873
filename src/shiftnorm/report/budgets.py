"""Score of a run at a budget, in env frames or env steps (1 step = action_repeat frames).

Rule, so no number is ever interpolated or extrapolated: the evaluation at exactly the budget frame
if there is one; else the last evaluation at or before the budget, if it is at most one eval
interval earlier and the run itself reached the budget; else missing, with the reason.
"""

from __future__ import annotations

from dataclasses import dataclass

from shiftnorm.report.runs import COMPLETE, MISSING, Run


def fmt_frames(n: int) -> str:
    """200000 -> 200k, 1000000 -> 1M, 980000 -> 980k, 1234 -> 1,234."""
    if n >= 1_000_000 and n % 10_000 == 0:
        return f"{n / 1_000_000:g}M"
    if n >= 1000 and n % 100 == 0:
        return f"{n / 1000:g}k"
    return f"{n:,}"


@dataclass(frozen=True)
class Budget:
    amount: int
    unit: str  # "steps" (env/agent steps) or "frames" (env frames)

    @property
    def key(self) -> str:
        return f"{fmt_frames(self.amount)}_{self.unit}"

    @property
    def label(self) -> str:
        return f"{fmt_frames(self.amount)} env {self.unit}"

    def frames(self, action_repeat: int) -> int:
        return self.amount * action_repeat if self.unit == "steps" else self.amount


# Steps first: the paper's Table 2 ("100K/500K steps") is compared against these.
BUDGETS = (
    Budget(100_000, "steps"),
    Budget(500_000, "steps"),
    Budget(100_000, "frames"),
    Budget(500_000, "frames"),
)
FINAL = "final"  # each complete run's last evaluation


@dataclass(frozen=True)
class Lookup:
    value: float | None  # None: missing, see reason
    frame: int | None = None  # the evaluation frame the value comes from
    exact: bool = True  # False: the last evaluation before the budget, within one eval interval
    reason: str = ""


def value_at(run: Run, budget: Budget) -> Lookup:
    """The run's eval return at ``budget`` under the rule above."""
    if run.state == MISSING:
        return Lookup(None, reason=run.note)
    target = budget.frames(run.action_repeat)
    frames, returns = run.eval_frames, run.eval_returns
    hit = frames == target
    if hit.any():
        return Lookup(float(returns[hit][-1]), target)
    if run.frames < target:
        return Lookup(None, reason=f"reached {run.frames:,} frames < {target:,}")
    before = frames <= target
    interval = run.eval_interval
    if before.any() and interval is not None and target - frames[before][-1] <= interval:
        return Lookup(float(returns[before][-1]), int(frames[before][-1]), exact=False)
    last = f"last eval before it at {int(frames[before][-1]):,}" if before.any() else "no eval before it"
    return Lookup(None, reason=f"no eval within one interval of {target:,} frames ({last})")


def final_value(run: Run) -> Lookup:
    """A complete run's last evaluation; partial runs have no final score (they are not counted)."""
    if run.state != COMPLETE:
        return Lookup(None, reason=run.note)
    last = run.last_eval
    if last is None:
        return Lookup(None, reason="no evaluations")
    return Lookup(last[1], last[0])
