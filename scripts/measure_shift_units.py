"""How far the learned shift moves under each reading of its unit and optimizer (docs/shift-units.md).

Usage: python scripts/measure_shift_units.py --work DIR [--seeds 1] [--updates 300] [OVERRIDES]

Trains ShiftNorm once per reading (shift_units pixels | normalized x aug_optimizer sgd | adam) on the
same seeds and budget with ``shiftnorm-train`` (each run alone, its own MLflow store under DIR), then
reads the logged aug/mu_*, aug/sigma_* (pixels whatever the unit) and prints, per reading: the drift
of mu and sigma from (mu_0, sigma_0), the drift per update over the run's second half, that rate
projected to a 1M-frame run (250k updates at action repeat 2, one update per 2 env steps), and
whether it would reach a bound first (sigma -> 0, or |mu| at the clamp, pad = 4 px). Writes
DIR/shift_units.json and DIR/shift_units.png (mu_x, mu_y, sigma_x, sigma_y against frames).
The projection is linear in the measured rate: a trend, not a forecast of a run's learned shift.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

READINGS = [("pixels", "sgd"), ("pixels", "adam"), ("normalized", "sgd"), ("normalized", "adam")]
SERIES = ("mu_x", "mu_y", "sigma_x", "sigma_y")
PAD_PX = 4
# A 1M-frame run at action repeat 2 updates once every 2 env steps: 1e6 / 2 / 2 updates
UPDATES_PER_1M_FRAMES = 1_000_000 // 2 // 2


def train(work: Path, units: str, optimizer: str, seed: int, updates: int, extra: list[str]) -> Path:
    folder = work / f"{units}-{optimizer}-s{seed}"
    if (folder / "mlflow.db").is_file() and (folder / "done").is_file():
        return folder  # measured before: reuse
    folder.mkdir(parents=True, exist_ok=True)
    seed_frames = 2000
    frames = seed_frames + updates * 2 * 2  # 2 env steps per update, 2 frames per step
    overrides = [
        "agent=shiftnorm",
        "preset=learn_check",
        "perf.cpu_mode=manual",  # the measured table is fp32 eager whatever the CPU
        "trainer.precision=32-true",  # fp32: the fast path on AVX2 (bf16 is emulated there)
        f"agent.model.shift_units={units}",
        f"agent.model.aug_optimizer={optimizer}",
        f"seed={seed}",
        f"task.num_train_frames={frames}",
        f"agent.loop.num_seed_frames={seed_frames}",
        "eval_every_frames=0",
        "log_every_frames=100",
        "video.enabled=false",
        *extra,
    ]
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    env.setdefault("MUJOCO_GL", "egl")
    start = time.time()
    subprocess.run(
        [sys.executable, "-m", "shiftnorm.train", *overrides], cwd=folder, env=env, check=True,
        stdout=(folder / "train.log").open("w"), stderr=subprocess.STDOUT,
    )  # fmt: skip
    (folder / "done").write_text(f"{time.time() - start:.0f} s\n")
    return folder


def series(folder: Path) -> dict[str, list[tuple[int, float]]]:
    from mlflow.tracking import MlflowClient

    client = MlflowClient(f"sqlite:///{folder}/mlflow.db")
    (run,) = client.search_runs([client.get_experiment_by_name("shiftnorm").experiment_id])
    return {
        name: sorted((m.step, m.value) for m in client.get_metric_history(run.info.run_id, f"aug/{name}"))
        for name in SERIES
    }


def summarize(s: dict[str, list[tuple[int, float]]], mu0: float, sigma0: float) -> dict[str, float]:
    frames = [f for f, _ in s["mu_x"]]
    n_updates = (frames[-1] - frames[0]) / 4  # between the first and the last logged update
    half = len(frames) // 2

    def rate(name: str, start: float) -> float:  # |drift| per update over the run's second half
        (f0, v0), (f1, v1) = s[name][half], s[name][-1]
        return abs(v1 - v0) / max((f1 - f0) / 4, 1)

    out: dict[str, float] = {"updates": n_updates}
    for name, start in (("mu_x", mu0), ("mu_y", mu0), ("sigma_x", sigma0), ("sigma_y", sigma0)):
        out[f"{name}_end"] = s[name][-1][1]
        out[f"{name}_drift"] = s[name][-1][1] - start
        out[f"{name}_rate"] = rate(name, start)
        out[f"{name}_1M"] = out[f"{name}_rate"] * UPDATES_PER_1M_FRAMES
    return out


def plot(results: dict[str, dict[str, list[tuple[int, float]]]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(results), 2, figsize=(9, 2.2 * len(results)), squeeze=False)
    for row, (name, s) in enumerate(results.items()):
        for col, (a, b) in enumerate((("mu_x", "mu_y"), ("sigma_x", "sigma_y"))):
            ax = axes[row][col]
            for key in (a, b):
                ax.plot([f for f, _ in s[key]], [v for _, v in s[key]], label=key)
            ax.set_title(f"{name}: {'mu' if col == 0 else 'sigma'} (px)", fontsize=9)
            ax.legend(fontsize=7)
            ax.ticklabel_format(useOffset=False)
    axes[-1][0].set_xlabel("frames")
    axes[-1][1].set_xlabel("frames")
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, required=True)
    parser.add_argument("--seeds", type=int, nargs="+", default=[1])
    parser.add_argument("--updates", type=int, default=300)
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    mu0, sigma0 = 0.0, 2.581988897  # conf/agent/shiftnorm.yaml
    table, trajectories = {}, {}
    for units, optimizer in READINGS:
        for seed in args.seeds:
            name = f"{units}/{optimizer} s{seed}"
            folder = train(args.work, units, optimizer, seed, args.updates, args.overrides)
            s = series(folder)
            trajectories[name] = s
            table[name] = summarize(s, mu0, sigma0) | {"wall": (folder / "done").read_text().strip()}
            r = table[name]
            mu_rate = max(r["mu_x_rate"], r["mu_y_rate"])
            sigma_rate = max(r["sigma_x_rate"], r["sigma_y_rate"])
            print(
                f"{name}: {r['updates']:.0f} updates; drift mu ({r['mu_x_drift']:+.2e}, "
                f"{r['mu_y_drift']:+.2e}) px, sigma ({r['sigma_x_drift']:+.2e}, "
                f"{r['sigma_y_drift']:+.2e}) px; "
                f"per update |mu| {mu_rate:.2e}, |sigma| {sigma_rate:.2e} px; at 1M frames |mu| "
                f"{mu_rate * UPDATES_PER_1M_FRAMES:.3g}, |sigma| {sigma_rate * UPDATES_PER_1M_FRAMES:.3g} px"
                f" (mu clamp {PAD_PX} px, sigma_0 {sigma0:.2f} px); {r['wall']}",
                flush=True,
            )
    (args.work / "shift_units.json").write_text(json.dumps(table, indent=2) + "\n")
    plot(trajectories, args.work / "shift_units.png")
    print(f"wrote {args.work / 'shift_units.json'} and {args.work / 'shift_units.png'}")


if __name__ == "__main__":
    main()
