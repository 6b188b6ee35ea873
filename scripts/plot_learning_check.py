"""docs/images/learning-check-curves.png: the learning check's calibration runs (docs/learning-check.md),
eval return against env frames, from the CSVs in docs/learning-check/. Measured data only; run
`python scripts/plot_learning_check.py` after adding runs."""

from __future__ import annotations

import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

DATA = Path(__file__).resolve().parents[1] / "docs" / "learning-check"
OUT = DATA.parent / "images" / "learning-check-curves.png"
THRESHOLD, BEST_CONSTANT = 150, 175  # conf/learn_check.yaml; docs/learning-check.md (174.9 / 178.1)
PANELS = {
    "DrQ-v2 (60k frames)": [
        ("calibration-K-seed1.csv", "seed 1", "C0", "-"),
        ("calibration-J-seed2.csv", "seed 2", "C0", "--"),
        ("calibration-F2-broken-seed1.csv", "actor sign flipped, seed 1", "C3", ":"),
    ],
    "ShiftNorm (20k frames)": [
        ("calibration-N-shiftnorm-eager-seed1.csv", "seed 1", "C1", "-"),
        ("calibration-N-shiftnorm-eager-seed2.csv", "seed 2", "C1", "--"),
        ("calibration-O-shiftnorm-broken-seed1.csv", "actor sign flipped, seed 1", "C3", ":"),
    ],
}
RANDOM = [("random-K-seed1.csv", "random policy, seed 1"), ("random-K-seed2.csv", "random policy, seed 2")]


def eval_curve(name: str) -> tuple[list[int], list[float]]:
    with (DATA / name).open() as f:
        rows = [r for r in csv.DictReader(f) if r["kind"] == "eval"]
    return [int(r["frame"]) for r in rows], [float(r["return"]) for r in rows]


def main() -> None:
    fig, axes = plt.subplots(1, 2, figsize=(12, 3.6), sharey=True)
    for ax, (title, runs) in zip(axes, PANELS.items(), strict=True):
        last = 0
        for name, label, color, style in runs:
            frames, returns = eval_curve(name)
            ax.plot(frames, returns, style, color=color, marker="o", ms=3, label=label)
            last = max(last, frames[-1])
        for name, label in RANDOM:
            frames, returns = eval_curve(name)
            kept = [(f, r) for f, r in zip(frames, returns, strict=True) if f <= last]
            ax.plot(*zip(*kept, strict=True), color="0.6", lw=1, label=label)
        ax.axhline(THRESHOLD, color="k", lw=0.8, ls="-.", label=f"threshold {THRESHOLD}")
        ax.axhline(
            BEST_CONSTANT, color="0.4", lw=0.8, ls=(0, (1, 3)), label=f"best constant action ~{BEST_CONSTANT}"
        )
        ax.set_title(title)
        ax.set_xlabel("env frames")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("eval return (3 episodes)")
    axes[1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    fig.suptitle(
        "Learning check, cartpole_swingup at reduced size (48x48, bf16, AMX CPU): not the paper's settings",
        fontsize=9,
    )
    fig.tight_layout()
    OUT.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT, dpi=110)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
