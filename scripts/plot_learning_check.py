"""docs/images/learning-check-curves.png: the learning check's recorded runs at its budget since
2026-12-24 (docs/learning-check.md "The budget since 2026-12-24"), and
docs/images/learning-check-longer.png: the runs at longer budgets than the check's (runs D1, D2, D4, D5, D4a,
S4, "Twice DrQ-v2's budget on these cores" and after), eval return against env frames, from the CSVs in
docs/learning-check/. Measured data only; run `python scripts/plot_learning_check.py` after adding
runs."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from shiftnorm.config.compose import CONF_DIR
from shiftnorm.learn_check import load_check_config
from shiftnorm.learn_check_store import read_curve

DATA = Path(__file__).resolve().parents[1] / "docs" / "learning-check"
OUT = DATA.parent / "images" / "learning-check-curves.png"
OUT_LONGER = DATA.parent / "images" / "learning-check-longer.png"
THRESHOLDS = load_check_config(CONF_DIR / "learn_check.yaml")["thresholds"]
BEST_CONSTANT = 175  # measured per seed by the command: 173.9-175.3 (docs/learning-check.md)
STYLES = {1: "-", 2: "--", 3: "-.", 4: ":", 5: (0, (5, 1))}
PANELS = {
    "DrQ-v2 (60k frames, noise annealed over 10k env steps)": (
        "drqv2",
        "C0",
        {
            1: "candidate-P1-drqv2-48px-b32-anneal10k-fp32-avx2-seed1.csv",
            2: "candidate-H5-drqv2-48px-b32-anneal10k-fp32-avx2-seed2.csv",
            3: "candidate-H6-drqv2-48px-b32-anneal10k-fp32-avx2-seed3.csv",
            4: "candidate-K2-drqv2-48px-b32-anneal10k-fp32-avx2-seed4.csv",
            5: "candidate-P5-drqv2-48px-b32-anneal10k-fp32-avx2-seed5.csv",
        },
    ),
    "ShiftNorm (30k frames, Table 3's noise)": (
        "shiftnorm",
        "C1",
        {
            1: "candidate-M1-shiftnorm-48px-b32-30k-fp32-avx2-seed1.csv",
            2: "candidate-N2-shiftnorm-48px-b32-30k-fp32-avx2-seed2.csv",
            3: "candidate-L1-shiftnorm-48px-b32-30k-fp32-avx2-seed3.csv",
            4: "candidate-M4-shiftnorm-48px-b32-30k-fp32-avx2-seed4.csv",
            5: "candidate-M5-shiftnorm-48px-b32-30k-fp32-avx2-seed5.csv",
        },
    ),
}
# the negative controls at this budget, all breaking ShiftNorm: (run, control, seed, colour)
CONTROL_RUNS = [
    ("R2b", "blind", 2, "C3"),
    ("R2a", "action_shuffle", 2, "C2"),
    ("R2c", "reward_shuffle", 2, "C4"),
    ("R2d", "actor_sign", 2, "C5"),
    ("R4a", "action_shuffle", 4, "C9"),  # caught: 95.1 (213.4 at 10k frames)
    ("R5a", "action_shuffle", 5, "C6"),  # the check fails on it: 183.7 against the healthy M5's 164.7
    ("R4b", "blind", 4, "navy"),  # caught: 75.3
    ("R4c", "reward_shuffle", 4, "maroon"),  # caught: 75.3 (at the push as R4b; their curves overlap)
    ("R5b", "blind", 5, "C7"),  # caught: 75.0
    ("R5c", "reward_shuffle", 5, "C8"),  # caught: 119.2 (163.2 at its last evaluation)
    ("R4d", "actor_sign", 4, "olive"),  # caught: 16.8 (104.3 at 10k frames)
    ("R5d", "actor_sign", 5, "teal"),  # caught: 11.3 (93.8 at 10k frames)
]
CONTROLS = {
    "ShiftNorm (30k frames, Table 3's noise)": [
        (
            f"control-{run}-{name}-shiftnorm-48px-b32-30k-fp32-avx2-seed{seed}.csv",
            f"control {name}, seed {seed}",
            color,
        )
        for run, name, seed, color in CONTROL_RUNS
    ]
}
RANDOM = ("random-Z-fp32-seed2.csv", "random policy, seed 2")
# the runs at longer budgets (docs/learning-check.md "Twice DrQ-v2's budget" and after):
# (curve, label, colour, line style)
LONGER_RUNS = [
    (
        f"candidate-D{s}-drqv2-48px-b32-anneal10k-120k-fp32-avx2-seed{s}.csv",
        f"D{s}: DrQ-v2, 120k, seed {s}",
        "C0",
        STYLES[s],
    )
    for s in (1, 2, 4, 5)
] + [
    (
        "control-D4a-action_shuffle-drqv2-48px-b32-anneal10k-120k-fp32-avx2-seed4.csv",
        "D4a: DrQ-v2's action_shuffle, 120k, seed 4",
        "C2",
        ":",
    ),
    (
        "candidate-S4-shiftnorm-48px-b32-60k-fp32-avx2-seed4.csv",
        "S4: ShiftNorm, 60k (Table 3's noise), seed 4",
        "C1",
        ":",
    ),
]
RANDOMS_LONGER = {1: "random-M0-fp32-avx2-seed1.csv"} | {s: f"random-Z-fp32-seed{s}.csv" for s in (2, 4, 5)}
# the best of 100 untrained feedback laws on any of seeds 1-5 (docs/learning-check.md, run R4a and F13)
BEST_UNTRAINED_LAW = 234.8


def eval_curve(name: str) -> tuple[list[int], list[float]]:
    frames, returns = zip(*read_curve(DATA / name), strict=True)
    return list(frames), list(returns)


def plot_longer_budgets() -> None:
    """The runs past the check's budget, all at its sizes but for task.num_train_frames."""
    fig, ax = plt.subplots(figsize=(9, 4.2))
    for name, label, color, style in LONGER_RUNS:
        ax.plot(*eval_curve(name), color=color, ls=style, marker="o", ms=3, label=label)
    for seed, name in RANDOMS_LONGER.items():
        ax.plot(*eval_curve(name), color="0.6", lw=1, ls=STYLES[seed], label=f"random policy, seed {seed}")
    for value, label, style in (
        (THRESHOLDS["drqv2"], f"the check's threshold {THRESHOLDS['drqv2']}", "-."),
        (BEST_CONSTANT, f"best constant action ~{BEST_CONSTANT}", (0, (1, 3))),
        (BEST_UNTRAINED_LAW, f"best untrained feedback law of seeds 1-5: {BEST_UNTRAINED_LAW}", "--"),
    ):
        ax.axhline(value, color="k", lw=0.8, ls=style, label=label)
    ax.set_xlabel("env frames")
    ax.set_ylabel("eval return (10 episodes)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    ax.set_title(
        "Longer budgets than the check's, cartpole_swingup (48x48, batch 32, fp32, AVX2-only CPU)", fontsize=9
    )
    fig.tight_layout()
    fig.savefig(OUT_LONGER, dpi=110)
    print(f"wrote {OUT_LONGER}")


def main() -> None:
    fig, axes = plt.subplots(1, 2, figsize=(14, 3.8), sharey=True)
    for ax, (title, (agent, color, runs)) in zip(axes, PANELS.items(), strict=True):
        last = 0
        for seed, name in runs.items():
            frames, returns = eval_curve(name)
            ax.plot(frames, returns, ls=STYLES[seed], color=color, marker="o", ms=3, label=f"seed {seed}")
            last = max(last, frames[-1])
        for name, label, control_color in CONTROLS.get(title, []):
            ax.plot(*eval_curve(name), color=control_color, marker="x", ms=4, lw=1, label=label)
        frames, returns = eval_curve(RANDOM[0])
        kept = [(f, r) for f, r in zip(frames, returns, strict=True) if f <= last]
        ax.plot(*zip(*kept, strict=True), color="0.6", lw=1, label=RANDOM[1])
        threshold = THRESHOLDS[agent]
        ax.axhline(threshold, color="k", lw=0.8, ls="-.", label=f"threshold {threshold}")
        ax.axhline(
            BEST_CONSTANT, color="0.4", lw=0.8, ls=(0, (1, 3)), label=f"best constant action ~{BEST_CONSTANT}"
        )
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("env frames")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("eval return (10 episodes)")
    axes[0].legend(fontsize=7, loc="upper left")
    # two columns: the seeds, 12 controls, the random policy and both lines do not fit one
    axes[1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), ncols=2)
    fig.suptitle(
        "Learning check, cartpole_swingup at its reduced budget (48x48, batch 32, fp32, AVX2-only CPU): "
        "not the paper's settings",
        fontsize=9,
    )
    fig.tight_layout()
    OUT.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT, dpi=110)
    print(f"wrote {OUT}")
    plot_longer_budgets()


if __name__ == "__main__":
    main()
