"""The learned shift in the learning check's ShiftNorm runs: how far μ and σ moved (docs/shift-units.md).

Usage: python scripts/learn_check_shift.py --work DIR [DIR ...] [--out DIR]

Reads every ShiftNorm run in each DIR/mlflow.db (the check's store, experiment ``learn-check``), and prints
per run: its reading (agent.model.shift_units / aug_optimizer), precision, evaluation curve, and the
drift of μ and σ (logged in pixels whatever the unit) from (μ₀, σ₀) with the range each went
through, the per-update rate over the run's second half and that rate projected to a 1M-frame run
(scripts/measure_shift_units.py's ``summarize``). Writes OUT/learn-check-shift.json and
OUT/learn-check-shift.png (μ_x, μ_y, σ_x, σ_y against frames).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from measure_shift_units import SERIES, plot, summarize


def shiftnorm_runs(work: Path) -> list:
    from mlflow.tracking import MlflowClient

    client = MlflowClient(f"sqlite:///{work.resolve()}/mlflow.db")
    experiment = client.get_experiment_by_name("learn-check")
    if experiment is None:
        raise SystemExit(f"learn_check_shift: no learn-check experiment in {work}/mlflow.db")
    runs = [
        r for r in client.search_runs([experiment.experiment_id]) if r.info.run_name.startswith("shiftnorm-")
    ]
    return [(client, r) for r in sorted(runs, key=lambda r: r.info.start_time)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, nargs="+", required=True)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    out = args.out or args.work[0]
    out.mkdir(parents=True, exist_ok=True)
    table, trajectories = {}, {}
    for client, run in [pair for work in args.work for pair in shiftnorm_runs(work)]:
        p = run.data.params
        reading = f"{p.get('agent.model.shift_units', 'pixels')}/{p['agent.model.aug_optimizer']}"
        name = f"{reading} {p['trainer.precision']} s{p['seed']} ({run.info.run_id[:8]})"
        s = {
            k: sorted((m.step, m.value) for m in client.get_metric_history(run.info.run_id, f"aug/{k}"))
            for k in SERIES
        }
        if not s["mu_x"]:
            print(f"{name}: no aug/* series logged (status {run.info.status})")
            continue
        mu0, sigma0 = float(p.get("agent.model.mu_init", 0.0)), float(p["agent.model.sigma_init"])
        r = summarize(s, mu0, sigma0)
        r |= {f"{k}_min": min(v for _, v in s[k]) for k in SERIES} | {
            f"{k}_max": max(v for _, v in s[k]) for k in SERIES
        }
        curve = sorted(
            (m.step, m.value) for m in client.get_metric_history(run.info.run_id, "eval/episode_reward")
        )
        r |= {"status": run.info.status, "eval_curve": curve}
        table[name], trajectories[name] = r, s
        print(
            f"{name}, {run.info.status}: eval {', '.join(f'{f // 1000}k: {v:.1f}' for f, v in curve)}; "
            f"{r['updates']:.0f} updates; drift mu ({r['mu_x_drift']:+.3f}, {r['mu_y_drift']:+.3f}) px, "
            f"sigma ({r['sigma_x_drift']:+.3f}, {r['sigma_y_drift']:+.3f}) px; ranges mu_x "
            f"[{r['mu_x_min']:.3f}, {r['mu_x_max']:.3f}], mu_y [{r['mu_y_min']:.3f}, {r['mu_y_max']:.3f}], "
            f"sigma_x [{r['sigma_x_min']:.3f}, {r['sigma_x_max']:.3f}], sigma_y [{r['sigma_y_min']:.3f}, "
            f"{r['sigma_y_max']:.3f}]; per update over the second half |dmu| "
            f"{max(r['mu_x_rate'], r['mu_y_rate']):.2e}, "
            f"|dsigma| {max(r['sigma_x_rate'], r['sigma_y_rate']):.2e} px",
            flush=True,
        )
    (out / "learn-check-shift.json").write_text(json.dumps(table, indent=2) + "\n")
    if trajectories:
        plot(trajectories, out / "learn-check-shift.png")
    print(
        f"wrote {out / 'learn-check-shift.json'}"
        + (f" and {out / 'learn-check-shift.png'}" if trajectories else "")
    )


if __name__ == "__main__":
    main()
